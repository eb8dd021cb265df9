"""CRC first in every mode, 0xFFFFFFFF skips it, and the blind 41-byte windows (misalignment)."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from emulator import Emulator, EmulatorConfig, Mode
from protocol import (
    CRC_SKIP,
    FRAME_SIZE,
    EmergencyBegin,
    EmergencyEnd,
    MessageType,
    ModeChangeRun,
    Result,
    RunGetStatus,
    RunSetVelocity,
    crc_ok,
    encode,
)

from .conftest import Board, answer, exchange, raw_frame, snapshot

CRC_ERROR = Result.Error_UART_Crc


def corrupt_crc(frame: bytes) -> bytes:
    """The frame with one bit of its crc field flipped."""
    return frame[:1] + bytes((frame[1] ^ 0x01,)) + frame[2:]


@pytest.mark.parametrize("mode", [Mode.CONFIG, Mode.RUN, Mode.EMERGENCY])
def test_bad_crc_answers_crc_error_and_changes_nothing(board: Board, mode: Mode) -> None:
    if mode is not Mode.CONFIG:
        board.ok(ModeChangeRun())
    if mode is Mode.EMERGENCY:
        board.ok(EmergencyBegin())
    before = snapshot(board.emulator)
    for message in (ModeChangeRun(), RunSetVelocity(0.4, 0.0), EmergencyEnd(), EmergencyBegin()):
        assert answer(board.send(corrupt_crc(encode(message)), 1)[0]).result == CRC_ERROR
    assert snapshot(board.emulator) == before
    received = board.emulator.received
    assert [r.message for r in list(received)[-4:]] == [None] * 4


def test_bad_crc_beats_unknown_type(board: Board) -> None:
    (frame,) = board.send(raw_frame(200, crc=0x12345678), 1)
    assert frame[39] == CRC_ERROR


def test_crc_skip_value_is_accepted_in_every_mode(board: Board) -> None:
    assert board.request(ModeChangeRun(), crc=False).result == Result.Ok
    assert board.request(RunSetVelocity(0.1, 0.0), crc=False).result == Result.Ok
    assert board.emulator.setpoints[0] == pytest.approx(0.1)
    assert board.request(EmergencyBegin(), crc=False).result == Result.Ok
    assert board.request(EmergencyEnd(), crc=False).result == Result.Ok
    assert board.emulator.mode is Mode.RUN


def test_crc_skip_does_not_rescue_a_garbled_body(board: Board) -> None:
    frame = bytearray(encode(RunSetVelocity(0.1, 0.0), crc=False))
    frame[5:9] = b"\x00\x00\x80\x3f"  # linear 1.0 instead of 0.1: the firmware cannot tell
    board.ok(ModeChangeRun())
    assert board.send(bytes(frame), 1)[0][39] == Result.Ok
    assert board.emulator.setpoints[0] == pytest.approx(1.0)


def test_every_answer_has_a_real_crc(board: Board) -> None:
    """Board.check asserts each answer's CRC; a skip-CRC request still gets a real one."""
    (frame,) = board.send(encode(RunGetStatus(), crc=False), 1)
    assert crc_ok(frame)
    assert int.from_bytes(frame[1:5], "little") != CRC_SKIP


def test_a_lost_byte_draws_no_answer_then_heals_after_crc_and_overrun(board: Board) -> None:
    """protocol.md, "Misalignment": off by 40, the next frame's 40 leftover bytes arrive while
    the board answers Error_UART_Crc: they overrun, and the type-0 frame re-arms aligned."""
    board.ok(ModeChangeRun())
    status = encode(RunGetStatus())
    short = status[:20] + status[21:]  # one byte lost on the way
    assert board.send(short, 0) == []  # the window is one byte short: no answer
    crc, overrun = (answer(a) for a in board.send(status, 2))
    assert crc.result == CRC_ERROR and crc.type == MessageType.Response
    assert overrun.result == Result.Error_UART_Overrun and overrun.type == MessageType.None_
    assert board.request(RunGetStatus()).result == Result.Ok  # aligned again by itself


def test_one_extra_byte_misaligns_until_fillers_realign(board: Board) -> None:
    """Off by one byte: the leftover byte is held during the answer and starts the next
    window, so every frame draws Error_UART_Crc until fillers complete a window."""
    board.ok(ModeChangeRun())
    status = encode(RunGetStatus())
    assert board.send(b"\xaa", 0) == []
    for _ in range(3):
        assert [answer(a).result for a in board.send(status, 1)] == [CRC_ERROR]
    for _ in range(FRAME_SIZE - 2):  # the held byte is in the window: 40 fillers complete it
        assert board.send(b"\x00", 0) == []
        board.wait(0.002)
    (filler_answer,) = board.send(b"\x00", 1)  # waits for the whole answer
    assert answer(filler_answer).result == CRC_ERROR
    assert board.request(RunGetStatus()).result == Result.Ok  # aligned again


@pytest.mark.parametrize("extra", [1, 7, 40])
def test_fillers_needed_are_at_most_40(emulator: Emulator, extra: int) -> None:
    """After `extra` stray bytes, 41 − extra fillers realign; the last one draws the answer."""
    board_answers = emulator.feed(b"\xaa" * extra)
    assert board_answers == b""
    fillers = FRAME_SIZE - extra
    outputs = [emulator.feed(b"\x00") for _ in range(fillers)]
    assert [len(o) for o in outputs] == [0] * (fillers - 1) + [FRAME_SIZE]
    emulator.settle()  # the completing filler's whole answer, before anything else
    assert answer(exchange(emulator, encode(ModeChangeRun()))).result == Result.Ok


@settings(max_examples=60, deadline=None)
@given(st.lists(st.binary(min_size=0, max_size=100), max_size=12))
def test_on_an_instant_line_every_window_gets_exactly_one_answer(chunks: list[bytes]) -> None:
    """With answers taking no time, whatever the bytes and however they are split, each 41
    bytes draw one valid answer."""
    emulator = Emulator(EmulatorConfig(baud=None))
    out = b"".join(emulator.feed(chunk) for chunk in chunks)
    total = sum(len(c) for c in chunks)
    assert len(out) == (total // FRAME_SIZE) * FRAME_SIZE
    assert all(crc_ok(out[i : i + FRAME_SIZE]) for i in range(0, len(out), FRAME_SIZE))
    assert len(emulator.received) == total // FRAME_SIZE


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.binary(min_size=0, max_size=100),
                          st.floats(min_value=0.0, max_value=0.01)), max_size=12))
def test_on_the_real_line_every_window_and_every_overrun_gets_one_answer(
    chunks: list[tuple[bytes, float]],
) -> None:
    """At 115200 baud, bytes at any times: one Response per window taken in, one type-0
    Overrun per overrun, every answer a valid frame; nothing else."""
    emulator = Emulator()
    out = bytearray()
    for data, pause in chunks:
        out += emulator.advance(pause)
        out += emulator.feed(data)
    out += emulator.settle()
    frames = [bytes(out[i : i + FRAME_SIZE]) for i in range(0, len(out), FRAME_SIZE)]
    assert len(out) % FRAME_SIZE == 0 and all(crc_ok(f) for f in frames)
    responses = [f for f in frames if f[0] == MessageType.Response]
    overruns = [f for f in frames if f[0] == MessageType.None_]
    assert len(responses) + len(overruns) == len(frames)
    assert len(responses) == len(emulator.received)
    assert len(overruns) == emulator.hardware.uart.overruns
    assert all(f[39] == Result.Error_UART_Overrun for f in overruns)
