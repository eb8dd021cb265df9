"""FrameReader: a table of named corruptions, each fed whole, in halves and one byte at a time."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from protocol import (
    FrameReader,
    Message,
    MessageType,
    Response,
    Result,
    RunGetStatus,
    RunSetVelocity,
    encode,
)
from tests.protocol.conftest import Feeder
from tests.protocol.protocol_strategies import status

A_MSG, B_MSG, C_MSG = status(0), status(1), status(2)
D_MSG = Response(result=Result.Error_UART_Overrun, type=MessageType.None_)
OK_MSG = Response(result=Result.Ok)  # what a mode or config request gets: zeros but the type
A, B, C, D, OK = (encode(m) for m in (A_MSG, B_MSG, C_MSG, D_MSG, OK_MSG))
GARBAGE = b"\xde\xad\xbe\xef\x55\xaa\x00"


def flip(frame: bytes, index: int, mask: int = 0x04) -> bytes:
    """frame with the byte at index XOR-ed with mask."""
    return frame[:index] + bytes([frame[index] ^ mask]) + frame[index + 1 :]


def drop(frame: bytes, index: int) -> bytes:
    """frame without the byte at index."""
    return frame[:index] + frame[index + 1 :]


@dataclass(frozen=True)
class Corruption:
    """A damaged stream and what a reader must make of it."""

    name: str
    stream: bytes
    messages: tuple[Message, ...]
    crc_errors: int
    bytes_discarded: int
    pending: int = 0
    resyncs: int = 0
    shared_bytes: int = 0


CASES = [
    Corruption("clean", A + B + C + D, (A_MSG, B_MSG, C_MSG, D_MSG), 0, 0),
    Corruption("empty", b"", (), 0, 0),
    Corruption("garbage_before", GARBAGE + A + B, (A_MSG, B_MSG), 1, 7, resyncs=1),
    Corruption("garbage_between", A + GARBAGE + B, (A_MSG, B_MSG), 1, 7, resyncs=1),
    Corruption(
        "garbage_inside", A + B[:20] + GARBAGE + B[20:] + C, (A_MSG, C_MSG), 1, 48, resyncs=1
    ),
    Corruption("garbage_after", A + B + GARBAGE, (A_MSG, B_MSG), 0, 0, pending=7),
    Corruption("long_garbage_after", A + GARBAGE * 10, (A_MSG,), 1, 30, pending=40),
    Corruption("garbage_only", GARBAGE * 6, (), 1, 2, pending=40),
    Corruption("lost_type_byte", A + drop(B, 0) + C, (A_MSG, C_MSG), 1, 40, resyncs=1),
    Corruption("lost_crc_byte", A + drop(B, 3) + C, (A_MSG, C_MSG), 1, 40, resyncs=1),
    Corruption("lost_body_byte", A + drop(B, 20) + C, (A_MSG, C_MSG), 1, 40, resyncs=1),
    Corruption("lost_last_byte", A + drop(B, 40) + C, (A_MSG, C_MSG), 1, 40, resyncs=1),
    Corruption("lost_first_frame_byte", drop(A, 0) + B, (B_MSG,), 1, 40, resyncs=1),
    Corruption("flipped_type_byte", A + flip(B, 0, 0x01) + C, (A_MSG, C_MSG), 1, 41, resyncs=1),
    Corruption("flipped_crc_byte", A + flip(B, 2) + C, (A_MSG, C_MSG), 1, 41, resyncs=1),
    Corruption("flipped_body_byte", A + flip(B, 30) + C, (A_MSG, C_MSG), 1, 41, resyncs=1),
    Corruption("flipped_result_byte", A + flip(D, 39) + C, (A_MSG, C_MSG), 1, 41, resyncs=1),
    Corruption("flipped_last_frame", A + B + flip(C, 12), (A_MSG, B_MSG), 1, 1, pending=40),
    Corruption("joined_mid_frame", B[10:] + C + D, (C_MSG, D_MSG), 1, 31, resyncs=1),
    Corruption("request_echoed", A + encode(RunGetStatus()) + B, (A_MSG, B_MSG), 1, 41, resyncs=1),
    Corruption(
        "crc_skip_response", A + encode(Response(), crc=False) + B, (A_MSG, B_MSG), 1, 41, resyncs=1
    ),
    Corruption(
        "two_separate_damages",
        A + flip(B, 9) + C + drop(D, 5) + A,
        (A_MSG, C_MSG, A_MSG),
        2,
        81,
        resyncs=2,
    ),
    Corruption(
        "lost_zero_at_seam_before_uart_error",
        A + drop(OK, 30) + D + C,
        (A_MSG, OK_MSG, D_MSG, C_MSG),
        1,
        0,
        resyncs=1,
        shared_bytes=1,
    ),
    Corruption(
        "lost_type_byte_of_uart_error",
        A + drop(D, 0) + C,
        (A_MSG, D_MSG, C_MSG),
        1,
        0,
        resyncs=1,
        shared_bytes=1,
    ),
    Corruption(
        "two_lost_zeros_lose_that_frame_only",
        A + drop(drop(OK, 30), 20) + D + D,
        (A_MSG, D_MSG, D_MSG),
        1,
        39,
        resyncs=1,
    ),
    Corruption(
        "lost_zero_at_seam_then_garbage",
        drop(OK, 30) + D[:1] + GARBAGE + C,
        (OK_MSG, C_MSG),
        1,
        7,
        resyncs=1,
    ),
    Corruption(
        "adjacent_damages", A + flip(B, 9) + drop(C, 30) + D, (A_MSG, D_MSG), 1, 81, resyncs=1
    ),
]


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_corruption_case(case: Corruption, feeder: Feeder) -> None:
    """The intact frames come out in order, nothing damaged does, and the counters add up."""
    reader = FrameReader()
    assert tuple(feeder(reader, case.stream)) == case.messages
    assert reader.frames == len(case.messages)
    assert reader.crc_errors == case.crc_errors
    assert reader.bytes_discarded == case.bytes_discarded
    assert reader.resyncs == case.resyncs
    assert reader.pending == case.pending
    assert reader.shared_bytes == case.shared_bytes
    consumed = reader.frames * 41 - reader.shared_bytes + reader.bytes_discarded + reader.pending
    assert consumed == len(case.stream)


@pytest.mark.parametrize("offset", range(len(A + B) + 1))
def test_two_frames_split_at_every_offset(offset: int) -> None:
    """Each feed returns exactly the frames it completed; bytes after a good frame are kept."""
    reader = FrameReader()
    first = reader.feed((A + B)[:offset])
    assert first == [A_MSG, B_MSG][: offset // 41]
    assert reader.feed((A + B)[offset:]) == [A_MSG, B_MSG][offset // 41 :]
    counters = (reader.frames, reader.crc_errors, reader.bytes_discarded, reader.pending)
    assert counters == (2, 0, 0, 0)


@pytest.mark.parametrize("offset", range(0, 83, 7))
def test_damaged_stream_split_at_offsets_recovers_the_same(offset: int) -> None:
    """A flipped frame followed by two good ones, split anywhere: same frames, same counters."""
    stream = flip(A, 20) + B + C
    reader = FrameReader()
    out = reader.feed(stream[:offset]) + reader.feed(stream[offset:])
    assert out == [B_MSG, C_MSG]
    assert (reader.crc_errors, reader.bytes_discarded, reader.resyncs) == (1, 41, 1)


def test_default_reader_takes_only_what_a_firmware_sends() -> None:
    """Types 0 and 1 are read; host requests with a valid CRC are slid over."""
    reader = FrameReader()
    assert reader.feed(encode(RunSetVelocity(0.5, 0.25)) + D) == [D_MSG]
    assert reader.bytes_discarded == 41


def test_reader_for_host_frames_reads_requests() -> None:
    """With accept set to every type (the firmware's side) requests are read too."""
    reader = FrameReader(accept=list(MessageType))
    assert reader.feed(encode(RunSetVelocity(0.5, 0.25)) + A) == [RunSetVelocity(0.5, 0.25), A_MSG]


def test_reader_refuses_to_accept_a_type_that_does_not_exist() -> None:
    """accept naming type 11 is a programming error: ValueError up front, not a crash in feed."""
    with pytest.raises(ValueError, match="11"):
        FrameReader(accept=[1, 11])


def test_clear_drops_pending_bytes_and_counts_them() -> None:
    """clear() after a timeout: the partial frame is discarded, the next full frame is read."""
    reader = FrameReader()
    reader.feed(A[:30])
    assert reader.clear() == 30
    assert reader.pending == 0 and reader.bytes_discarded == 30
    assert reader.feed(B) == [B_MSG]
