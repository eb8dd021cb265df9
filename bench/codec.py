"""Codec cost: encode + decode vs a bare struct, CRC cost, framer throughput, batch decoding."""

from __future__ import annotations

import random
import struct
import time

import numpy as np

from protocol import FrameReader, Response, Result, decode, encode
from protocol.batch import decode_responses
from protocol.crc import crc32_mpeg2, crc32_mpeg2_bitwise

from .common import Row, per_call

_BARE = struct.Struct("<BIii6fHBx")
_SAMPLE = Response(120, -118, 1.25, -0.5, 0.96, -0.28, 0.3, 0.1, 20, Result.Ok)


def _bare_roundtrip() -> None:
    """The simplest code doing the same job: pack and unpack the layout, no CRC, no objects."""
    frame = _BARE.pack(1, 0, 120, -118, 1.25, -0.5, 0.96, -0.28, 0.3, 0.1, 20, 0)
    _BARE.unpack(frame)


def _noisy_stream(frames: int, seed: int) -> bytes:
    """Frames with 1 % of bytes flipped and 0.5 % dropped."""
    rng = random.Random(seed)
    clean = b"".join(encode(Response(ticks_left=i)) for i in range(frames))
    out = bytearray()
    for byte in clean:
        roll = rng.random()
        if roll < 0.005:
            continue
        out.append(byte ^ 0x5A if roll < 0.015 else byte)
    return bytes(out)


def _batch_columns(recorded: bytes) -> object:
    """Decode a recording into owned columns plus the heading, the way a log analysis would."""
    table = decode_responses(recorded).copy()
    return np.arctan2(-table["orientation_y"], table["orientation_x"])


def run(quick: bool = False) -> list[Row]:
    """Measure the codec; quick=True takes a fraction of a second."""
    number = 200 if quick else 20000
    frame = encode(_SAMPLE)
    ours = per_call(lambda: decode(encode(_SAMPLE)), number=number)
    bare = per_call(_bare_roundtrip, number=number)
    crc_fast = per_call(lambda: crc32_mpeg2(frame), number=number)
    crc_bitwise = per_call(lambda: crc32_mpeg2_bitwise(frame), number=max(20, number // 50))
    rows = [
        Row("encode+decode per frame", ours * 1e6, "µs"),
        Row("bare struct pack+unpack per frame", bare * 1e6, "µs", "baseline"),
        Row("codec / bare struct", ours / bare, "ratio", "CRC both ways + dataclasses"),
        Row("CRC-32/MPEG-2 per frame (zlib on reversed bits)", crc_fast * 1e6, "µs"),
        Row("CRC bitwise reference / zlib trick", crc_bitwise / crc_fast, "ratio"),
        Row("CRC share of encode+decode", 2 * crc_fast / ours, "fraction"),
    ]
    frames = 300 if quick else 20000
    for label, stream in (
        ("clean", b"".join(encode(Response(ticks_left=i)) for i in range(frames))),
        ("noisy (1 % flipped, 0.5 % dropped)", _noisy_stream(frames, seed=7)),
    ):
        start = time.perf_counter()
        reader = FrameReader()
        reader.feed(stream)
        elapsed = time.perf_counter() - start
        rows.append(Row(f"framer throughput, {label}", len(stream) / elapsed / 1e6, "MB/s"))
    recorded = b"".join(encode(_SAMPLE) for _ in range(frames))
    per_frame = per_call(
        lambda: [decode(recorded[i : i + 41]) for i in range(0, len(recorded), 41)], number=1
    )
    batch = per_call(lambda: _batch_columns(recorded), number=5)
    rows.append(Row("per-frame decode / numpy batch decode", per_frame / batch, "ratio",
                    f"{frames} recorded frames; batch copies columns, computes θ, skips CRC"))
    rows.append(Row("serial line rate at 115200 baud", 115200 / 10 / 1e6, "MB/s",
                    "what the framer must keep up with"))
    return rows
