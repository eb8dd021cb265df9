"""CRC-32/MPEG-2 (poly 0x04C11DB7, init 0xFFFFFFFF, no reflection, no final XOR).

Computed through zlib's reflected CRC-32 on bit-reversed bytes, which runs in C:
reflecting input and output turns CRC-32/MPEG-2 into the reflected algorithm.
"""

import zlib

_REVERSE_BYTE = bytes(int(f"{b:08b}"[::-1], 2) for b in range(256))


def _reverse32(value: int) -> int:
    """Reverse the 32 bits of value."""
    return int.from_bytes(value.to_bytes(4, "little").translate(_REVERSE_BYTE), "big")


def crc32_mpeg2(data: bytes) -> int:
    """Return the CRC-32/MPEG-2 of data (check value 0x0376E6E7 for b"123456789")."""
    raw = zlib.crc32(bytes(data).translate(_REVERSE_BYTE)) ^ 0xFFFFFFFF
    return _reverse32(raw)


def crc32_mpeg2_bitwise(data: bytes) -> int:
    """Reference implementation, one bit at a time (for tests and benchmarks)."""
    crc = 0xFFFFFFFF
    for byte in data:
        crc ^= byte << 24
        for _ in range(8):
            crc = ((crc << 1) ^ 0x04C11DB7) if crc & 0x80000000 else (crc << 1)
            crc &= 0xFFFFFFFF
    return crc
