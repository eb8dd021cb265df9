"""Bit-exact float32 NaNs: struct's "f" quiets signalling NaNs, these helpers keep every bit.

A float32 NaN is carried in a Python float (a double) with its payload shifted into the
double's top mantissa bits, the conversion the hardware does for quiet NaNs, so a frame
decoded and encoded again keeps its bytes even when a field holds a signalling NaN.
"""

from __future__ import annotations

import re
import struct

_F32_EXPONENT = 0x7F800000
_F32_MANTISSA = 0x007FFFFF
_F32_QUIET = 0x00400000
_SHIFT = 52 - 23


def float32_nan_from_bits(bits: int) -> float:
    """The float holding the float32 NaN with these 32 bits (sign and payload kept)."""
    sign = (bits >> 31) & 1
    double_bits = (sign << 63) | (0x7FF << 52) | ((bits & _F32_MANTISSA) << _SHIFT)
    value: float = struct.unpack("<d", struct.pack("<Q", double_bits))[0]
    return value


def float32_nan_bits(value: float) -> int:
    """The 32 bits of the float32 NaN a NaN float stands for (inverse of float32_nan_from_bits)."""
    double_bits: int = struct.unpack("<Q", struct.pack("<d", value))[0]
    mantissa = (double_bits >> _SHIFT) & _F32_MANTISSA
    if not mantissa:  # payload only in bits a float32 cannot hold: make it a quiet NaN
        mantissa = _F32_QUIET
    return ((double_bits >> 63) << 31) | _F32_EXPONENT | mantissa


def float_fields(fmt: struct.Struct) -> tuple[tuple[int, int], ...]:
    """(value index, byte offset) of every "f" field of a packed little-endian format."""
    fields: list[tuple[int, int]] = []
    index, offset = 0, 0
    for count_text, code in re.findall(r"(\d*)([a-zA-Z?])", fmt.format.lstrip("<")):
        size = struct.calcsize("<" + code)
        for _ in range(int(count_text or 1)):
            if code == "f":
                fields.append((index, offset))
            index, offset = index + 1, offset + size
    return tuple(fields)
