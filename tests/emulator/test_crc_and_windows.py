"""CRC first in every mode, 0xFFFFFFFF skips it, and the blind 41-byte windows (misalignment)."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from emulator import Emulator, Mode
from protocol import (
    CRC_SKIP,
    FRAME_SIZE,
    EmergencyBegin,
    EmergencyEnd,
    ModeChangeRun,
    Result,
    RunGetStatus,
    RunSetVelocity,
    crc_ok,
    encode,
)

from .conftest import Board, answer, raw_frame, snapshot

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


def test_a_lost_byte_misaligns_until_a_filler_realigns(board: Board) -> None:
    """protocol.md, "Misalignment": no answer, then CRC errors, then one filler fixes it."""
    board.ok(ModeChangeRun())
    status = encode(RunGetStatus())
    short = status[:20] + status[21:]  # one byte lost on the way
    # 40 + 41 + 41 bytes = two windows and 40 left over: the first request got no answer
    answers = board.send(short + status + status, 2)
    assert [answer(a).result for a in answers] == [CRC_ERROR, CRC_ERROR]
    assert board.emulator.pending_bytes == 40
    assert [answer(a).result for a in board.send(status, 1)] == [CRC_ERROR]  # still misaligned
    (filler_answer,) = board.send(b"\x00", 1)  # the filler completes the window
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
    assert answer(emulator.feed(encode(ModeChangeRun()))).result == Result.Ok


@settings(max_examples=60, deadline=None)
@given(st.lists(st.binary(min_size=0, max_size=100), max_size=12))
def test_every_window_gets_exactly_one_answer(chunks: list[bytes]) -> None:
    """Whatever the bytes and however they are split, each 41 bytes draw one valid answer."""
    emulator = Emulator()
    out = b"".join(emulator.feed(chunk) for chunk in chunks)
    total = sum(len(c) for c in chunks)
    assert len(out) == (total // FRAME_SIZE) * FRAME_SIZE
    assert all(crc_ok(out[i : i + FRAME_SIZE]) for i in range(0, len(out), FRAME_SIZE))
    assert len(emulator.received) == total // FRAME_SIZE
