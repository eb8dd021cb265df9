"""The blocking answer (firmware.md item 2): held bytes, overruns, lost frames, self-healing.

In virtual time (bytes at chosen instants, or back to back at line rate) and through the
paced transport in real time.
"""

from __future__ import annotations

import socket

import pytest
import serial

from emulator import Emulator, EmulatorConfig, Mode, load_profile
from emulator.hardware import ANSWER_LATENCY_NS
from emulator.transport import serve_pty, serve_tcp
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

from .conftest import answer, exchange, feed_paced, recv_frame, send

FRAME_S = FRAME_SIZE * 10 / 115200
"""One frame on the line at 115200 baud: 3.559 ms."""
LATENCY_S = ANSWER_LATENCY_NS / 1e9
"""From the window's last byte to the answer's first bit."""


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
    assert emulator.line_free_at - emulator.now == pytest.approx(FRAME_S + LATENCY_S, abs=1e-9)
    assert emulator.hardware.uart.frame_ns == 3_559_028
    assert 0 < LATENCY_S < 10 / 115200  # less than a byte: the line discipline is the same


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


def test_after_two_frames_back_to_back_the_next_frame_is_answered_normally() -> None:
    """The second frame is lost whole: even its last byte arrives before the first answer
    is out (the handler takes a few µs before the answer's first bit). The type-0 frame
    follows and reception restarts on a clean 41-byte boundary."""
    emulator = running()
    out = feed_paced(emulator, encode(RunGetStatus()) + encode(RunSetVelocity(0.3, 0.0)))
    out += emulator.settle()
    assert [(r.type, r.result) for r in answers(out)] == [
        (MessageType.Response, Result.Ok), (MessageType.None_, Result.Error_UART_Overrun)]
    assert emulator.pending_bytes == 0
    for _ in range(3):
        out = feed_paced(emulator, encode(RunGetStatus())) + emulator.settle()
        assert [(r.type, r.result) for r in answers(out)] == [(MessageType.Response, Result.Ok)]


def test_two_velocity_frames_back_to_back_in_run_and_the_board_drives_on() -> None:
    """The overrun stops the motors for one tick; the setpoint stands, the robot keeps going
    and every status after it is answered."""
    emulator = Emulator(EmulatorConfig(watchdog_ms=600_000))
    profile = load_profile()
    for message in (profile.robot, profile.pid, profile.led, ModeChangeRun()):
        assert send(emulator, message).result == Result.Ok
    assert send(emulator, RunSetVelocity(0.3, 0.0)).result == Result.Ok
    emulator.advance(1.0)
    out = feed_paced(emulator, encode(RunSetVelocity(0.3, 0.0)) * 2) + emulator.settle()
    assert [(r.type, r.result) for r in answers(out)] == [
        (MessageType.Response, Result.Ok), (MessageType.None_, Result.Error_UART_Overrun)]
    start, began = emulator.ground_truth.x, emulator.now
    for _ in range(25):
        emulator.advance(0.02)
        out = feed_paced(emulator, encode(RunGetStatus())) + emulator.settle()
        assert [r.result for r in answers(out)] == [Result.Ok]
    speed = (emulator.ground_truth.x - start) / (emulator.now - began)
    assert speed == pytest.approx(0.3, rel=0.1)
    assert emulator.mode is Mode.RUN


def test_a_one_byte_offset_costs_a_frame_time_per_answer_until_fillers_complete_the_window(
) -> None:
    """Off by one: every frame completes a window one byte early, its answer holds the line
    (and the control loop) for a whole frame time, the frame's last byte is held and starts
    the next window. Single fillers, each sent when the board has answered or not at all,
    complete the window after 40: that answer too takes a frame time, then it is aligned."""
    emulator = running()
    emulator.feed(b"\xaa")
    for _ in range(3):
        out = emulator.feed(encode(RunGetStatus())[:40])
        assert emulator.line_free_at - emulator.now == pytest.approx(FRAME_S + LATENCY_S)
        assert emulator.cpu_busy
        out += emulator.feed(encode(RunGetStatus())[40:]) + emulator.settle()
        assert [r.result for r in answers(out)] == [Result.Error_UART_Crc]
        assert emulator.pending_bytes == 1
    fillers = 0
    while True:
        out = emulator.feed(b"\x00")
        fillers += 1
        if out:
            break
        emulator.advance(0.002)
    assert fillers == 40 and [r.result for r in answers(out)] == [Result.Error_UART_Crc]
    assert emulator.line_free_at - emulator.now == pytest.approx(FRAME_S + LATENCY_S)
    emulator.settle()
    assert emulator.pending_bytes == 0
    assert send(emulator, RunGetStatus()).result == Result.Ok


def test_a_frame_sent_once_the_answer_is_out_is_answered() -> None:
    emulator = running()
    emulator.feed(encode(RunGetStatus()))
    emulator.advance(FRAME_S + LATENCY_S)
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
    emulator.advance(FRAME_S + LATENCY_S)  # the overrun is reported now
    assert emulator.duty == (0, 0)
    emulator.advance(emulator.line_free_at - emulator.now - 1e-6)  # its type-0 frame stalls
    assert emulator.duty == (0, 0)  # the loop: no tick while it goes out
    emulator.advance(1e-6)  # the merged tick (it reads a speed too high: see test_stall)
    assert emulator.duty != (0, 0)
    emulator.advance(1 / emulator.config.control_hz)  # and the next one drives on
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


def test_over_tcp_two_frames_back_to_back_then_the_next_is_answered() -> None:
    """Through a real socket at 115200: Ok, the type-0 overrun, then Ok again and again."""
    with serve_tcp(baud=115200) as handle:
        host, port = handle.url.removeprefix("socket://").rsplit(":", 1)
        with socket.create_connection((host, int(port)), timeout=5.0) as client:
            client.sendall(encode(ModeChangeRun()))
            assert answer(recv_frame(client)).result == Result.Ok
            for _ in range(3):
                client.sendall(encode(RunSetVelocity(0.2, 0.0)) * 2)
                first, second = answer(recv_frame(client)), answer(recv_frame(client))
                assert (first.type, first.result) == (MessageType.Response, Result.Ok)
                assert (second.type, second.result) == (MessageType.None_,
                                                        Result.Error_UART_Overrun)
                client.sendall(encode(RunGetStatus()))
                status = answer(recv_frame(client))
                assert (status.type, status.result) == (MessageType.Response, Result.Ok)
        with handle.lock:
            assert handle.emulator.pending_bytes == 0
            assert handle.emulator.setpoints[0] == pytest.approx(0.2)


def test_the_unpaced_transport_answers_instantly_and_never_overruns() -> None:
    with serve_pty() as handle:
        with serial.serial_for_url(handle.url, baudrate=115200, timeout=5.0) as port:
            port.write(encode(ModeChangeRun()) + encode(RunGetStatus()))
            assert [answer(port.read(FRAME_SIZE)).result for _ in range(2)] == [Result.Ok] * 2
        with handle.lock:
            assert handle.emulator.hardware.uart.overruns == 0
