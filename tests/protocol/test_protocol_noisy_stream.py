"""A seeded stream with 1 % of bytes corrupted and 0.5 % dropped: every intact frame survives."""

from __future__ import annotations

import random
from dataclasses import dataclass

import pytest

from protocol import FrameReader, MessageType, Response, Result, encode
from protocol.framer import MAX_SHARED_BYTES

FRAMES = 5000
CORRUPT_RATE = 0.01
DROP_RATE = 0.005


@dataclass(frozen=True)
class NoisyStream:
    """The damaged bytes, the frames that went in, and which of them survived."""

    data: bytes
    frames: list[bytes]
    intact: frozenset[int]
    """Frames no fault touched."""
    after_damage: frozenset[int]
    """Intact frames right after a damaged one."""
    whole: frozenset[int]
    """Frames whose 41 bytes all arrived in place (up to MAX_SHARED_BYTES early): intact ones, and
    damaged ones made whole because the dropped byte was one of a run of equal bytes (zeros) that
    continues into the next frame, or back into the previous one (which then lost its last byte)."""


def unique_response(rng: random.Random, index: int) -> Response:
    """A plausible status Response whose ticks_left makes it unique in the stream."""
    kind = MessageType.None_ if index % 97 == 0 else MessageType.Response
    return Response(
        ticks_left=index,
        ticks_right=rng.randrange(-500, 500),
        position_x=rng.uniform(-10, 10),
        position_y=rng.uniform(-10, 10),
        orientation_x=rng.uniform(-1, 1),
        orientation_y=rng.uniform(-1, 1),
        velocity_linear=rng.uniform(-1, 1),
        velocity_angular=rng.uniform(-2, 2),
        delta_millis=rng.randrange(65536),
        result=rng.choice([Result.Ok] * 20 + list(Result)),
        type=kind,
    )


def make_noisy_stream(seed: int, count: int = FRAMES) -> NoisyStream:
    """count frames; each byte is dropped with DROP_RATE or changed with CORRUPT_RATE."""
    rng = random.Random(seed)
    frames = [encode(unique_response(rng, i)) for i in range(count)]
    out = bytearray()
    touched: set[int] = set()
    starts: list[int] = []
    for index, frame in enumerate(frames):
        starts.append(len(out))
        for byte in frame:
            draw = rng.random()
            if draw < DROP_RATE:
                touched.add(index)
            elif draw < DROP_RATE + CORRUPT_RATE:
                out.append(byte ^ rng.randrange(1, 256))
                touched.add(index)
            else:
                out.append(byte)
    intact = frozenset(set(range(count)) - touched)
    after = frozenset(i for i in intact if i - 1 in touched)
    whole = frozenset(
        i
        for i, at in enumerate(starts)
        if frames[i] in out[max(0, at - MAX_SHARED_BYTES) : at + 41]
    )
    return NoisyStream(bytes(out), frames, intact, after, whole)


def read_in_serial_sized_chunks(stream: bytes, seed: int) -> tuple[FrameReader, list[bytes]]:
    """Feed the stream in random chunks of 1..300 bytes, as reads from a port would; frames out."""
    rng = random.Random(seed)
    reader = FrameReader()
    frames: list[bytes] = []
    pos = 0
    while pos < len(stream):
        size = rng.randint(1, 300)
        frames += [encode(m) for m in reader.feed(stream[pos : pos + size])]
        pos += size
    return reader, frames


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_every_intact_frame_is_recovered_and_nothing_else(seed: int) -> None:
    """No frame comes out that was not sent; every intact frame does, and every one made whole."""
    noisy = make_noisy_stream(seed)
    reader, out = read_in_serial_sized_chunks(noisy.data, seed)
    index_of = {frame: i for i, frame in enumerate(noisy.frames)}
    assert all(frame in index_of for frame in out), "a frame came out that was never sent"
    recovered = [index_of[frame] for frame in out]
    assert recovered == sorted(recovered), "frames came out of order or twice"
    assert 0.45 < len(noisy.intact) / FRAMES < 0.65  # (1 - 0.015) ** 41 ≈ 0.54: the faults landed
    assert noisy.after_damage, "no intact frame directly follows a damaged one: the test is moot"
    assert noisy.intact <= noisy.whole
    assert noisy.intact <= set(recovered), (
        f"lost intact frames {sorted(noisy.intact - set(recovered))}"
    )
    assert set(recovered) == noisy.whole
    assert reader.frames == len(noisy.whole)
    consumed = reader.frames * 41 - reader.shared_bytes + reader.bytes_discarded + reader.pending
    assert consumed == len(noisy.data)


def test_a_byte_lost_at_a_seam_costs_no_frame() -> None:
    """Seed 6 drops a zero at the end of frame 2618, just before the UART-error frame 2619.

    The damaged frame verifies anyway (the next frame's type byte 0 fills the gap) and shares
    that byte with frame 2619, which the reader must still find (it did not before the fix).
    """
    noisy = make_noisy_stream(6)
    assert 2618 not in noisy.intact and 2618 in noisy.whole and 2619 in noisy.intact
    assert noisy.frames[2619][0] == MessageType.None_
    reader, out = read_in_serial_sized_chunks(noisy.data, 6)
    assert noisy.frames[2618] in out and noisy.frames[2619] in out
    assert reader.shared_bytes >= 1
