"""The blocking answer (firmware.md item 2): held bytes, overruns, lost frames, self-healing.

In virtual time (bytes at chosen instants, or back to back at line rate) and through the
paced transport in real time.
"""

from __future__ import annotations

import pytest
import serial

from emulator import Emulator, EmulatorConfig, Mode, load_profile
from emulator.transport import serve_pty
from protocol import (
    FRAME_SIZE,
    MessageType,
    ModeChangeRun,
    Response,
    Result,
    RunGetStatus,
    RunSetVelocity,
    decode,
    encode,
)

from .conftest import answer, exchange, feed_paced, send

FRAME_S = FRAME_SIZE * 10 / 115200
"""One frame on the line at 115200 baud: 3.559 ms."""


def answers(out: bytes) -> list[Response]:
    """The board's output as Responses (type 1 or type 0)."""
    frames = [decode(out[i : i + FRAME_SIZE]) for i in range(0, len(out), FRAME_SIZE)]
    assert all(isinstance(f, Response) for f in frames)
    return frames  # type: ignore[return-value]


def running() -> Emulator:
    """A board in Run with its line idle."""
    emulator = Emulator(EmulatorConfig(control_hz=100.0))
    assert send(emulator, ModeChangeRun()).result == Result.Ok
    return emulator


def test_an_answer_occupies_the_line_for_one_frame_time() -> None:
    emulator = running()
    emulator.feed(encode(RunGetStatus()))
    assert emulator.line_free_at - emulator.now == pytest.approx(FRAME_S, abs=1e-9)
    assert emulator.hardware.uart.frame_ns == 3_559_028


def test_a_frame_sent_before_the_answer_is_out_is_lost_and_draws_a_type_0_overrun() -> None:
    emulator = running()
    out = emulator.feed(encode(RunGetStatus()))
    emulator.advance(FRAME_S / 2)
    out += exchange(emulator, encode(RunSetVelocity(0.3, 0.0)))
    status, overrun = answers(out)
    assert status.result == Result.Ok and status.type is MessageType.Response
    assert overrun.type is MessageType.None_ and overrun.result == Result.Error_UART_Overrun
    assert emulator.setpoints == (0.0, 0.0)  # the velocity never arrived
    assert [r.message for r in emulator.received][-1] == RunGetStatus()
    assert emulator.pending_bytes == 0  # re-armed with an empty window
    assert send(emulator, RunGetStatus()).result == Result.Ok  # and aligned


def test_two_frames_back_to_back_at_line_rate_lose_the_second() -> None:
    """Never pipeline: the second frame's bytes arrive during the first one's answer."""
    emulator = running()
    out = feed_paced(emulator, encode(RunGetStatus()) + encode(RunSetVelocity(0.3, 0.0)))
    out += emulator.settle()
    assert [(r.type, r.result) for r in answers(out)] == [
        (MessageType.Response, Result.Ok), (MessageType.None_, Result.Error_UART_Overrun)]
    assert emulator.setpoints == (0.0, 0.0)


def test_a_frame_sent_once_the_answer_is_out_is_answered() -> None:
    emulator = running()
    emulator.feed(encode(RunGetStatus()))
    emulator.advance(FRAME_S)
    assert answers(exchange(emulator, encode(RunSetVelocity(0.3, 0.0))))[0].result == Result.Ok
    assert emulator.setpoints[0] == pytest.approx(0.3)


def test_one_byte_during_the_answer_is_held_and_starts_the_next_window() -> None:
    emulator = running()
    emulator.feed(encode(RunGetStatus()))
    emulator.advance(FRAME_S / 2)
    assert emulator.feed(b"\x00") == b""
    assert emulator.pending_bytes == 0  # held in the UART, not yet in the window
    assert emulator.settle() == b""  # no overrun for a single byte
    assert emulator.pending_bytes == 1


def test_a_filler_sent_before_the_completing_fillers_answer_is_out_misaligns_by_one() -> None:
    """protocol.md: wait for the whole answer to the completing filler before sending more."""
    emulator = running()
    emulator.feed(b"\xaa" * 30)
    for _ in range(10):
        emulator.advance(0.002)
        assert emulator.feed(b"\x00") == b""
    emulator.advance(0.002)
    assert answer(emulator.feed(b"\x00")).result == Result.Error_UART_Crc  # completes it
    emulator.advance(0.002)  # "a few ms" is not enough: the answer takes 3.56 ms
    emulator.feed(b"\x00")
    emulator.settle()
    assert emulator.pending_bytes == 1
    assert answer(exchange(emulator, encode(RunGetStatus()))).result == Result.Error_UART_Crc


@pytest.mark.parametrize("extra", [2, 3, 20, 40])
def test_misaligned_by_two_or_more_heals_after_one_crc_and_one_overrun(extra: int) -> None:
    emulator = running()
    assert emulator.feed(b"\xaa" * extra) == b""
    assert emulator.pending_bytes == extra
    for feed in (exchange, lambda e, d: feed_paced(e, d) + e.settle()):
        out = feed(emulator, encode(RunGetStatus()))
        assert [(r.type, r.result) for r in answers(out)] == [
            (MessageType.Response, Result.Error_UART_Crc),
            (MessageType.None_, Result.Error_UART_Overrun)]
        assert emulator.pending_bytes == 0
        assert send(emulator, RunGetStatus()).result == Result.Ok
        emulator.feed(b"\xaa" * extra)


def test_misaligned_by_one_stays_misaligned_frame_after_frame() -> None:
    emulator = running()
    emulator.feed(b"\xaa")
    for _ in range(5):
        out = feed_paced(emulator, encode(RunGetStatus())) + emulator.settle()
        assert [r.result for r in answers(out)] == [Result.Error_UART_Crc]
        assert emulator.pending_bytes == 1
    assert emulator.hardware.uart.overruns == 0


def test_an_overrun_stops_the_motors_for_one_tick_only() -> None:
    """The type-0 answer runs the UART error path (item 10): one tick without drive."""
    emulator = Emulator()
    profile = load_profile()
    for message in (profile.robot, profile.pid, profile.led, ModeChangeRun()):
        send(emulator, message)
    send(emulator, RunSetVelocity(0.3, 0.0))
    emulator.advance(1.0)
    emulator.feed(encode(RunGetStatus()) * 2)
    emulator.advance(FRAME_S)  # the overrun is reported now
    assert emulator.duty == (0, 0)
    emulator.advance(1 / emulator.config.control_hz)
    assert emulator.duty[0] > 0 and emulator.duty[1] > 0
    assert emulator.mode is Mode.RUN


def test_the_paced_transport_loses_a_pipelined_frame_and_heals_a_long_misalignment() -> None:
    """In real time over a pty at 115200 baud: the same line discipline as in virtual time."""
    with serve_pty(baud=115200) as handle:
        with handle.lock:
            assert handle.emulator.hardware.uart.frame_ns == 3_559_028
        with serial.serial_for_url(handle.url, baudrate=115200, timeout=5.0) as port:
            port.write(encode(ModeChangeRun()))
            assert answer(port.read(FRAME_SIZE)).result == Result.Ok
            port.write(encode(RunGetStatus()) + encode(RunSetVelocity(0.3, 0.0)))
            first, second = answer(port.read(FRAME_SIZE)), answer(port.read(FRAME_SIZE))
            assert (first.type, first.result) == (MessageType.Response, Result.Ok)
            assert (second.type, second.result) == (MessageType.None_, Result.Error_UART_Overrun)
            with handle.lock:
                assert handle.emulator.setpoints == (0.0, 0.0)
            port.write(b"\xaa" * 5)
            port.write(encode(RunGetStatus()))
            crc, overrun = answer(port.read(FRAME_SIZE)), answer(port.read(FRAME_SIZE))
            assert (crc.result, overrun.result) == (Result.Error_UART_Crc,
                                                    Result.Error_UART_Overrun)
            port.write(encode(RunGetStatus()))
            assert answer(port.read(FRAME_SIZE)).result == Result.Ok


def test_the_unpaced_transport_answers_instantly_and_never_overruns() -> None:
    with serve_pty() as handle:
        with serial.serial_for_url(handle.url, baudrate=115200, timeout=5.0) as port:
            port.write(encode(ModeChangeRun()) + encode(RunGetStatus()))
            assert [answer(port.read(FRAME_SIZE)).result for _ in range(2)] == [Result.Ok] * 2
        with handle.lock:
            assert handle.emulator.hardware.uart.overruns == 0
