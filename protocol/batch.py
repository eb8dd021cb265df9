"""Batch decoding of recorded, aligned Response streams with numpy (for logs and benchmarks)."""

from __future__ import annotations

import numpy as np

from .codec import FRAME_SIZE

RESPONSE_DTYPE = np.dtype(
    [
        ("type", "u1"),
        ("crc", "<u4"),
        ("ticks_left", "<i4"),
        ("ticks_right", "<i4"),
        ("position_x", "<f4"),
        ("position_y", "<f4"),
        ("orientation_x", "<f4"),
        ("orientation_y", "<f4"),
        ("velocity_linear", "<f4"),
        ("velocity_angular", "<f4"),
        ("delta_millis", "<u2"),
        ("result", "u1"),
        ("_pad", "V1"),
    ]
)
assert RESPONSE_DTYPE.itemsize == FRAME_SIZE


def decode_responses(stream: bytes) -> np.ndarray:
    """View a whole number of aligned Response frames as a structured array (no CRC check)."""
    if len(stream) % FRAME_SIZE:
        raise ValueError(f"stream length {len(stream)} is not a multiple of {FRAME_SIZE}")
    return np.frombuffer(stream, dtype=RESPONSE_DTYPE)
