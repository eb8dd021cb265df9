"""Fault hooks on a real emulator: record what it produced, lose exactly one byte, hang it."""

from __future__ import annotations

import random
import threading

from emulator.transport import ByteFaults, EmulatorHandle
from protocol import FRAME_SIZE, Response, decode, encode


class ProducedFrames:
    """Every frame the emulator put on the line, before the line damaged it (wraps feed/advance)."""

    def __init__(self, handle: EmulatorHandle) -> None:
        self._handle = handle
        self._frames: set[bytes] = set()
        self.count = 0
        with handle.lock:
            emulator = handle.emulator
            feed, advance = emulator.feed, emulator.advance

            def recording_feed(data: bytes) -> bytes:
                return self._record(feed(data))

            def recording_advance(seconds: float) -> bytes:
                return self._record(advance(seconds))

            emulator.feed = recording_feed  # type: ignore[method-assign]
            emulator.advance = recording_advance  # type: ignore[method-assign]

    def _record(self, out: bytes) -> bytes:
        """Remember each whole frame in out (the board only ever sends whole frames)."""
        for start in range(0, len(out) - FRAME_SIZE + 1, FRAME_SIZE):
            self._frames.add(out[start : start + FRAME_SIZE])
            self.count += 1
        return out

    def produced(self, answer: Response) -> bool:
        """True if answer is, byte for byte, a frame the emulator sent."""
        with self._handle.lock:
            return encode(answer) in self._frames

    def positions(self) -> set[tuple[float, float]]:
        """(x, y) of every status frame produced."""
        with self._handle.lock:
            frames = list(self._frames)
        out = set()
        for frame in frames:
            message = decode(frame)
            assert isinstance(message, Response)
            out.add((message.position_x, message.position_y))
        return out


class LoseOneByte(ByteFaults):
    """Host → board: the first byte of the next chunk is lost, once; then a clean line."""

    def __init__(self) -> None:
        super().__init__(0.0, 0.0, random.Random(0))
        self.armed = threading.Event()
        self.armed.set()

    def apply(self, data: bytes) -> bytes:
        """data, less its first byte the first time."""
        if data and self.armed.is_set():
            self.armed.clear()
            self.dropped += 1
            return data[1:]
        return data


def lose_one_byte(handle: EmulatorHandle) -> LoseOneByte:
    """Make the next host → board chunk lose its first byte (a misaligned firmware window)."""
    hook = LoseOneByte()
    handle.to_board = hook
    return hook


def add_stray_byte(handle: EmulatorHandle) -> None:
    """One extra byte reaches the board's UART (line noise): its window is one byte ahead."""
    with handle.lock:
        handle.emulator.feed(b"\x00")
