"""Hypothesis over the server's wire (framer + decoder inside `FramedPort`), arbitrary bytes in.

The line is pyserial's real `loop://` transport with a hook: instead of echoing what the host
writes, each write puts the next scripted reply from the "board" on the line. tests/protocol
covers the bare FrameReader; here the whole request → answer path gets the bytes.
"""

from __future__ import annotations

from collections import deque

from hypothesis import given, settings
from hypothesis import strategies as st
from serial.urlhandler.protocol_loop import Serial as LoopSerial

from p3dx_web.link.wire import FramedPort, LinkStats
from protocol import MessageType, Response, Result, RunGetStatus, RunSetVelocity, crc_ok, encode
from tests.protocol.protocol_strategies import responses

PROPERTY = settings(deadline=None, max_examples=150)


class ScriptedLine(LoopSerial):  # type: ignore[misc]
    """loop:// whose far end answers each write with the next scripted reply (or nothing)."""

    def __init__(self, replies: list[bytes]) -> None:
        super().__init__(None, timeout=0.001, write_timeout=1.0)
        self.replies = deque(replies)
        self.port = "loop://"
        self.open()

    def write(self, data: bytes) -> int:
        """Swallow the request; put the next reply on the line."""
        if self.replies:
            for byte in self.replies.popleft():
                self.queue.put(bytes((byte,)))
        return len(data)


def transact(
    replies: list[bytes], timeout: float = 0.004
) -> tuple[Response | None, list[Response], LinkStats]:
    """One GetStatus through a FramedPort on the scripted line: answer, events, counters.

    The short default keeps byte-soup examples (often answerless) quick; a test that expects
    an answer passes a long timeout, since a loaded machine can take more than 4 ms to read
    a few hundred bytes off loop:// one at a time."""
    events: list[Response] = []
    stats = LinkStats()
    line = ScriptedLine(replies)
    wire = FramedPort(line, crc=True, timeout=timeout, stats=stats, on_event=events.append)
    try:
        return wire.transact(RunGetStatus()), events, stats
    finally:
        wire.close()


@given(st.lists(st.binary(max_size=120), max_size=4))
@PROPERTY
def test_byte_soup_never_raises_and_never_yields_a_frame_that_fails_crc(
    replies: list[bytes],
) -> None:
    answer, events, stats = transact(replies)
    line = b"".join(replies)
    for message in ([answer] if answer else []) + events:
        assert crc_ok(encode(message)) and encode(message) in line
    if answer is not None:
        assert answer.type is MessageType.Response
        assert answer.result != Result.Error_FaultPinTriggered
    assert stats.rx_frames >= len(events)


unsolicited = st.one_of(
    responses(MessageType.None_),
    st.builds(Response, result=st.just(Result.Error_FaultPinTriggered)),
)


@given(st.lists(unsolicited, max_size=3), responses(), st.binary(max_size=30))
@PROPERTY
def test_unsolicited_frames_ahead_of_the_answer_are_events_and_the_answer_is_found(
    before: list[Response], real: Response, garbage: bytes
) -> None:
    if real.result == Result.Error_FaultPinTriggered or 4 <= int(real.result) <= 10:
        real = Response(result=Result.Ok)  # the answer under test is an ordinary one
    reply = garbage + b"".join(encode(m) for m in before) + encode(real)
    answer, events, _ = transact([reply], timeout=2.0)
    assert [encode(e) for e in events] == [encode(m) for m in before]
    assert answer is not None and encode(answer) == encode(real)


# ---- the UART-error resend and a latch (third review, finding 4) ----


class CountingLine(ScriptedLine):
    """The scripted line, counting the frames the host wrote."""

    def __init__(self, replies: list[bytes]) -> None:
        super().__init__(replies)
        self.written: list[bytes] = []

    def write(self, data: bytes) -> int:
        self.written.append(bytes(data))
        return super().write(data)


def resends(request: RunSetVelocity, *, blocked: bool) -> int:
    """How often request went out when its first answer is a UART error (Overrun, which
    starts no realignment) and preempt() says driving is blocked (or not)."""
    overrun = encode(Response(result=Result.Error_UART_Overrun))
    line = CountingLine([overrun, encode(Response(result=Result.Ok))])
    wire = FramedPort(line, crc=True, timeout=0.2, stats=LinkStats(), on_event=lambda _: None)
    wire.preempt = lambda: blocked
    try:
        wire.transact(request)
    finally:
        wire.close()
    return sum(frame == encode(request) for frame in line.written)


def test_a_moving_velocity_is_not_sent_again_after_a_uart_error_once_driving_is_blocked() -> None:
    """The link's preempt is "urgent work waits, or the blocker is set" (robot_link.py): an
    e-stop latched between the first send and the resend stops the resend."""
    moving = RunSetVelocity(0.3, 0.0)
    assert resends(moving, blocked=False) == 2  # resent when nothing blocks
    assert resends(moving, blocked=True) == 1   # not once blocked


def test_a_zero_is_sent_again_after_a_uart_error_even_when_blocked() -> None:
    assert resends(RunSetVelocity(0.0, 0.0), blocked=True) == 2
