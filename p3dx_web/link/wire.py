"""`FramedPort`: one request → one answer over an open pyserial port (used by one thread).

Errors (whose fault): `LinkError` → `LinkClosed` (the port is down or not there: local,
HTTP 503) and `LinkTimeout` (the board did not answer in time: remote, HTTP 504).

A request that draws no answer within the timeout is counted and late bytes are drained
for one more timeout; the first one clears `answering` at once (told to `on_answering`), so
a silent board is reported after one missed answer, not after the stall's three.

Misalignment (docs/firmware.md, the UART): the board answers a 41-byte window when its last
byte arrives and sends the answer blocking; a byte arriving meanwhile is held and starts the
next window, a second one overruns, and the board then sends a type-0 Error_UART_Overrun
frame and re-arms with an empty window. So a window off by two or more bytes heals by itself
on the next frame (Error_UART_Crc, then the type-0): after every Error_UART_Crc answer the
port waits for that frame (one frame's time and the line's latency, from the RTT). Off by
exactly one byte stays so (each frame draws Error_UART_Crc, its last byte held over). An
Error_UART_Crc answer with no type-0 after it starts a realignment: one filler byte makes the
window two bytes off, and the next frame (the request sent again, or whatever urgent request
goes next) heals it as above: one filler and two frames, not forty fillers. A window that was
aligned after all (one corrupted frame) is one byte off after the filler and takes a second
step. A line whose board does not overrun (an unpaced emulator) shows it by two steps that
did not heal: then single fillers follow, each waiting as long for the answer that ends it
(nothing may be sent until that answer is fully in, or its next byte is held over and
misaligns the window again).

An answer with a UART error (4–10) means the firmware did nothing, so the request is sent
again (at most `UART_RETRIES` times, plus once after a realignment step); a poll or a
non-zero velocity is not sent again while `preempt()` says urgent work waits (an e-stop: it
goes next, and heals the window itself).
Unsolicited frames — Response{Error_FaultPinTriggered} and every type-0 (UART error) frame —
are counted, handed to `on_event`, and never taken as answers. `STALL_TIMEOUTS` timeouts in
a row mark the link stalled (silent board); the first answer after a stall may be a stale one
from a backlog, so it is not trusted: the line is drained until quiet and `recovered` tells
the owner to re-learn the mode.
"""

from __future__ import annotations

import contextlib
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass

import serial

from p3dx_web.core.logs import RepeatLimiter
from p3dx_web.link import fastport
from protocol import (
    FRAME_SIZE,
    FrameReader,
    MessageType,
    Request,
    Response,
    Result,
    RunGetStatus,
    RunSetVelocity,
    encode,
    result_name,
)

log = logging.getLogger(__name__)

FILLER = b"\x00"
MAX_FILLERS = 41
"""A misaligned board needs at most 40 (protocol.md); the 41st covers a board that was aligned
after all (two corrupted requests in a row), which 41 fillers leave aligned again."""
WAIT_MIN = 0.002
"""s: the shortest wait for what a filler or an Error_UART_Crc answer may draw: the answer
to a filler, or the type-0 Overrun frame after the answer (the wait is about one exchange,
the smoothed RTT, at most the transaction timeout; a late frame costs one more step)."""
POLL_STEP = 0.0005
"""s between looks at the input buffer while waiting for what a realignment step draws."""
CRC_STREAK = 1
"""Error_UART_Crc answers with no type-0 after them that start a realignment. One: a single
corrupted frame (the window aligned after all) costs one filler and two frames more, while
waiting for a second costs every misalignment one exchange."""
HEAL_STEPS = 2
"""Single-filler steps (filler, then a frame that should heal the window) before falling back
to filler after filler: the second covers a window that was aligned after all (a real CRC
error twice), which the first filler put one byte off."""
STALL_TIMEOUTS = 3
QUIET_DRAIN_MAX = 1.0
"""s: the longest a post-stall drain waits for the line to go quiet."""
RTT_SMOOTHING = 0.1
UART_RETRIES = 2
RESEND_AFTER_REALIGN = 4
"""At most this many more sends of one request, each after a realignment step or a heal."""
UART_ERRORS = frozenset(range(int(Result.Error_UART_Crc), int(Result.Error_UART_Overrun) + 1))


def preemptible(request: Request) -> bool:
    """Not sent again after a UART error while urgent work waits: a poll, a non-zero velocity
    (the next replaces it). A zero is: it is what stops the robot, the e-stop's first."""
    if request.__class__ is RunGetStatus:
        return True
    return isinstance(request, RunSetVelocity) and bool(request.linear or request.angular)


class LinkError(Exception):
    """The link could not carry a request."""


class LinkClosed(LinkError):
    """The serial port is not open (unplugged, not there yet, or the server is stopping)."""


class LinkTimeout(LinkError):
    """The board sent no answer within the transaction timeout."""


@dataclass
class LinkStats:
    """Counters of the link since start-up; rtt_ms is an EWMA of answered transactions."""

    tx_frames: int = 0
    rx_frames: int = 0
    crc_errors: int = 0
    timeouts: int = 0
    resyncs: int = 0
    realigns: int = 0
    faults: int = 0
    uart_errors: int = 0
    board_crc_errors: int = 0
    """Answers Error_UART_Crc: the board saw a bad frame (or a misaligned window)."""
    fillers: int = 0
    last_realign_fillers: int = 0
    self_realigns: int = 0
    """Misalignments the board healed by itself (Error_UART_Crc, then a type-0 Overrun)."""
    stalls: int = 0
    stalled: bool = False
    """STALL_TIMEOUTS or more timeouts in a row, nothing heard since."""
    answering: bool = True
    """False from the first request that drew no answer until the next answer."""
    reconnects: int = 0
    open_failures: int = 0
    early_bytes: int = 0
    """Bytes found waiting on the port when it was opened, before the server's first frame:
    not answers to us (a prober such as ModemManager was talking to the board)."""
    rtt_ms: float | None = None


@dataclass(frozen=True)
class LinkEvent:
    """An unsolicited frame from the board: the fault pin, or a type-0 UART error frame."""

    kind: str
    """"fault_pin" or "uart_error"."""
    result: str
    code: int
    stamp: float
    """Unix time it was read."""

    @classmethod
    def of(cls, frame: Response, stamp: float) -> LinkEvent:
        """The event a fault or UART-error frame stands for."""
        code = int(frame.result)
        name = result_name(code)
        kind = "uart_error" if frame.type is MessageType.None_ else "fault_pin"
        return cls(kind, name, code, stamp)

    def as_dict(self) -> dict[str, str | int | float]:
        """The event as the API shows it."""
        return {"kind": self.kind, "result": self.result, "code": self.code, "stamp": self.stamp}


class FramedPort:
    """An open port plus the host-side framer; `transact` raises serial errors to the caller."""

    def __init__(self, port: serial.SerialBase, *, crc: bool, timeout: float,
                 stats: LinkStats, on_event: Callable[[Response], None] | None = None,
                 tap: Callable[[str, bytes], None] | None = None) -> None:
        baud = getattr(port, "baudrate", None)
        self._frame_s = FRAME_SIZE * 10 / baud if isinstance(baud, int) and baud > 0 else 0.0
        """One frame's time on the line at the port's rate (0 if it has none)."""
        self.port = fastport.wrap(port)
        """The port, under `fastport` on POSIX (same timeouts, fewer system calls)."""
        self.tap = tap
        """Told every byte written ("tx") and read ("rx"), as it was (for a recorder)."""
        self._crc = crc
        self._timeout = timeout
        self.stats = stats
        self.on_event = on_event
        self.on_answering: Callable[[bool], None] | None = None
        """Told when `stats.answering` changes (a missed answer: before the drain)."""
        self.preempt: Callable[[], bool] | None = None
        """True when urgent work waits: a `preemptible` request that drew a UART error is
        not sent again (the urgent request goes next, and heals the window as well)."""
        self.recovered = False
        """Set when an answer ended a stall; the owner clears it after re-learning the mode."""
        self._reader = FrameReader()
        self._status_frame = encode(RunGetStatus(), crc=crc)
        """The poll's frame, encoded once: Run_GetStatus has no fields."""
        self._crc_streak = 0
        self._heal_steps = 0
        """Single-filler steps taken in the current realignment (0: none under way)."""
        self._resend = False
        """The last Error_UART_Crc answer led to a realignment step or healed the window."""
        self._timeout_streak = 0
        self._reader_crc_base = stats.crc_errors
        self._reader_resync_base = stats.resyncs
        self._repeats = RepeatLimiter(log)

    def close(self) -> None:
        """Close the port, ignoring errors of a port that is already gone."""
        with contextlib.suppress(serial.SerialException, OSError):
            self.port.close()

    def transact(self, request: Request) -> Response | None:
        """Send request, return its answer (re-sent after UART errors), None after a timeout."""
        answer = self._transact_once(request)
        retries, extra = UART_RETRIES, RESEND_AFTER_REALIGN
        while answer is not None and int(answer.result) in UART_ERRORS:
            if self._resend and extra:  # the window was just realigned: this one is owed
                retries, extra = max(retries, 1), extra - 1
            self._resend = False
            if retries <= 0 or (self.preempt is not None and preemptible(request)
                                and self.preempt()):
                break
            retries -= 1
            answer = self._transact_once(request)
        return answer

    def _transact_once(self, request: Request) -> Response | None:
        port = self.port
        if port.in_waiting:
            self._absorb(port.read(port.in_waiting))
        frame = (self._status_frame if request.__class__ is RunGetStatus
                 else encode(request, crc=self._crc))
        port.write(frame)
        if self.tap is not None:
            self.tap("tx", frame)
        stats = self.stats
        stats.tx_frames += 1
        sent = time.monotonic()
        answer = self._await_answer(sent + self._timeout)
        if answer is None:
            stats.timeouts += 1
            self._timeout_streak += 1
            if self._timeout_streak >= STALL_TIMEOUTS and not self.stats.stalled:
                self.stats.stalled = True
                self.stats.stalls += 1
            self._set_answering(False)
            self._drain()
            return None
        self._timeout_streak = 0
        self._set_answering(True)
        if self.stats.stalled:
            self._drain_until_quiet()  # this answer may belong to a request long gone
            self.stats.stalled = False
            self.recovered = True
            return None
        rtt = (time.monotonic() - sent) * 1000.0
        previous = stats.rtt_ms
        stats.rtt_ms = rtt if previous is None else (
            (1 - RTT_SMOOTHING) * previous + RTT_SMOOTHING * rtt)
        if answer.result == Result.Error_UART_Crc:
            self._after_crc_error()
        else:
            self._crc_streak = self._heal_steps = 0
        return answer

    def _set_answering(self, answering: bool) -> None:
        if self.stats.answering is not answering:
            self.stats.answering = answering
            if self.on_answering is not None:
                self.on_answering(answering)

    def _after_crc_error(self) -> None:
        """An Error_UART_Crc answer: healed by itself, or one realignment step more."""
        self.stats.board_crc_errors += 1
        self._crc_streak += 1
        if self._healed_itself():
            self._resend = True
            self._crc_streak = self._heal_steps = 0
        elif self._heal_steps >= HEAL_STEPS:  # it does not overrun: filler after filler
            self._resend = True
            self._crc_streak = self._heal_steps = 0
            self._fillers_until_answer()
        elif self._heal_steps or self._crc_streak >= CRC_STREAK:
            self._resend = True
            if not self._heal_steps:
                self.stats.realigns += 1
                self.stats.last_realign_fillers = 0
            self._crc_streak = 0
            self._heal_steps += 1
            if self._send_filler():  # it completed a window after all: aligned
                self._heal_steps = 0

    def _exchange_wait(self) -> float:
        """How long a whole frame the board sends right after what went last may take to be
        read: the smoothed RTT less one frame's time out (the request), plus WAIT_MIN; at
        most the timeout."""
        rtt = (self.stats.rtt_ms or 1000.0 * self._timeout) / 1000.0
        return min(self._timeout, max(0.0, rtt - self._frame_s) + WAIT_MIN)

    def _readable(self, deadline: float) -> bool:
        """Whether a byte came in before deadline (polled finely: the port's read timeout
        would overshoot the short waits of a realignment by up to its whole length)."""
        port = self.port
        while not port.in_waiting:
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            time.sleep(min(left, POLL_STEP))
        return True

    def _healed_itself(self) -> bool:
        """After an Error_UART_Crc answer: did a type-0 Overrun follow (window realigned)?"""
        uart_errors = self.stats.uart_errors
        deadline = time.monotonic() + self._exchange_wait()
        while time.monotonic() < deadline or self._reader.pending:
            if not self._reader.pending and not self._readable(deadline):
                break
            data = self.port.read(max(1, FRAME_SIZE - self._reader.pending))
            if data:
                deadline = max(deadline, time.monotonic() + self._timeout)  # finish the frame
            leftovers = self._absorb(data)
            if leftovers:  # not ours to take: an answer cannot come unasked
                log.warning("unexpected frame after an Error_UART_Crc answer: %s", leftovers)
            if self.stats.uart_errors != uart_errors:
                self.stats.self_realigns += 1
                if self._heal_steps:
                    self._log_realigned()
                else:
                    self._repeats.log(logging.INFO, "self", "the board realigned its receive "
                                      "window by itself (Error_UART_Crc, then a type-0 "
                                      "Overrun)")
                return True
            if not data and time.monotonic() >= deadline:
                break
        self._reader.clear()
        return False

    def _await_answer(self, deadline: float) -> Response | None:
        """The first answer to arrive before deadline (bytes read frame by frame, none lost)."""
        read, reader = self.port.read, self._reader
        while True:
            data = read(max(1, FRAME_SIZE - reader.pending))
            answers = self._absorb(data)
            if answers:
                # read() stops at one frame's worth of bytes, so this is at most one answer
                # and anything after it stays in the port for the next absorb.
                return answers[0]
            if time.monotonic() >= deadline:
                return None

    def _absorb(self, data: bytes) -> list[Response]:
        """Feed bytes to the framer; count; set unsolicited fault frames aside."""
        if not data:
            return []
        if self.tap is not None:
            self.tap("rx", data)
        answers: list[Response] = []
        stats, reader = self.stats, self._reader
        for message in reader.feed(data):
            assert isinstance(message, Response)
            stats.rx_frames += 1
            if message.type is MessageType.None_:
                stats.uart_errors += 1
            elif message.result == Result.Error_FaultPinTriggered:
                stats.faults += 1
            else:
                answers.append(message)
                continue
            if self.on_event is not None:
                self.on_event(message)
        stats.crc_errors = self._reader_crc_base + reader.crc_errors
        stats.resyncs = self._reader_resync_base + reader.resyncs
        return answers

    def _drain(self) -> None:
        """Wait one timeout for late bytes, then drop whatever is buffered."""
        time.sleep(self._timeout)
        if self.port.in_waiting:
            self._absorb(self.port.read(self.port.in_waiting))
        self._reader.clear()

    def _drain_until_quiet(self) -> None:
        """Read (and absorb) until no byte came for one timeout, then drop what is buffered."""
        end = time.monotonic() + QUIET_DRAIN_MAX
        quiet_since = time.monotonic()
        while time.monotonic() < end and time.monotonic() - quiet_since < self._timeout:
            data = self.port.read(max(1, self.port.in_waiting))
            if data:
                self._absorb(data)
                quiet_since = time.monotonic()
        self._reader.clear()

    def _send_filler(self) -> bool:
        """One filler byte; True if it drew an answer (read whole: the window is aligned)."""
        self.port.write(FILLER)
        if self.tap is not None:
            self.tap("tx", FILLER)
        self.stats.fillers += 1
        self.stats.last_realign_fillers += 1
        if self._readable(time.monotonic() + self._exchange_wait()):
            first = self.port.read(max(1, self.port.in_waiting))
            if first:
                self._finish_answer(first)
                self._log_realigned()
                return True
        return False

    def _fillers_until_answer(self) -> None:
        """Single filler bytes until one draws an answer: the board's window is aligned."""
        for _ in range(MAX_FILLERS):
            if self._send_filler():
                return
        self._repeats.log(logging.WARNING, "realign-failed", "%d filler bytes drew no answer: "
                          "the board may be silent", MAX_FILLERS)

    def _log_realigned(self) -> None:
        self._repeats.log(logging.INFO, "realign", "realigned the board's receive window with "
                          "%d filler bytes", self.stats.last_realign_fillers)

    def _finish_answer(self, data: bytes) -> None:
        """Read the rest of the answer a filler drew (nothing may be sent before it is in),
        and a type-0 frame that may follow it."""
        deadline = time.monotonic() + self._timeout
        while len(data) < FRAME_SIZE and time.monotonic() < deadline:
            data += self.port.read(FRAME_SIZE - len(data))
        if self.tap is not None:
            self.tap("rx", data)
        time.sleep(self._exchange_wait())
        if self.port.in_waiting:
            self._absorb(self.port.read(self.port.in_waiting))
        self._reader.clear()
