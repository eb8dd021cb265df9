"""Host-side framing of the firmware's byte stream, resynchronising after damage."""

from __future__ import annotations

from collections.abc import Iterable

from .codec import FRAME_SIZE, crc_matches, decode
from .messages import Message, MessageType

RESPONSE_TYPES = frozenset({MessageType.None_, MessageType.Response})
MAX_SHARED_BYTES = 4
"""How far back into the previous good frame a frame may start (bytes lost at the seam)."""


class FrameReader:
    """Turn a byte stream into messages; sans-I/O, in the h11 shape (feed, then take).

    The stream is a run of 41-byte frames with no marker between them::

        | type | crc (4, LE) | body (36) | type | crc | body | ...

    At the read position the next 41 bytes must form a frame whose type is accepted
    (by default 0 or 1, what a firmware sends) and whose CRC verifies. If they do
    not, the reader slides one byte and tries again, so it survives:

    - garbage before, inside or after a frame (the damaged frame is lost, the next one found);
    - a lost byte (the short frame fails its CRC; the next frame is found by sliding);
    - a flipped bit (CRC fails; the frame is dropped, never yielded);
    - a frame split across any number of `feed` calls (bytes wait for the rest);
    - bytes that follow a good frame (always kept, never discarded with it);
    - a lost byte at the seam of two frames that share it: a frame ending in zeros that lost
      one still verifies (the next frame's type 0 fills the gap), so the next frame starts
      inside it; when the window after a good frame fails, the reader first tries windows
      starting up to `MAX_SHARED_BYTES` back, before sliding forward.

    Counters: `frames` (yielded), `crc_errors` (aligned windows that did not verify:
    one per damage, not one per slid byte), `resyncs` (times a good frame was found
    again after damage), `bytes_discarded` (slid over), `shared_bytes` (bytes that served
    two frames). Always: frames·41 − shared_bytes + bytes_discarded + pending = bytes fed.
    """

    def __init__(self, accept: Iterable[int] = RESPONSE_TYPES) -> None:
        """Read frames whose type is in accept; ValueError if accept names no message type."""
        self._accept = frozenset(int(MessageType(t)) for t in accept)
        self._buffer = bytearray()
        self._kept = 0  # bytes at the buffer's start: the tail of the last good frame
        self._after_good = False  # the read position is right after a yielded frame
        self._hunting = False
        self.frames = 0
        self.crc_errors = 0
        self.resyncs = 0
        self.bytes_discarded = 0
        self.shared_bytes = 0

    @property
    def pending(self) -> int:
        """Bytes held that do not make a whole frame yet."""
        return len(self._buffer) - self._kept

    def _verifies(self, frame: bytes | bytearray) -> bool:
        """True if frame has an accepted type and a CRC that matches."""
        return frame[0] in self._accept and crc_matches(frame)

    def _shared_start(self, pos: int, lookback: int) -> int | None:
        """Start of a verifying window beginning 1..lookback bytes before pos, nearest first."""
        for shared in range(1, lookback + 1):
            if self._verifies(self._buffer[pos - shared : pos - shared + FRAME_SIZE]):
                return pos - shared
        return None

    def feed(self, data: bytes) -> list[Message]:
        """Add data; return every message that it completed, oldest first."""
        buffer = self._buffer
        if (len(data) == FRAME_SIZE and len(buffer) == self._kept and isinstance(data, bytes)
                and self._verifies(data)):
            return [self._take_aligned(data)]
        buffer += data
        out: list[Message] = []
        pos = self._kept
        lookback = self._kept if self._after_good else 0
        end = len(buffer) - FRAME_SIZE
        while pos <= end:
            start: int | None = pos
            if not self._verifies(buffer[pos : pos + FRAME_SIZE]):
                start = self._shared_start(pos, lookback) if self._after_good else None
                if not self._hunting:
                    self._hunting = True
                    self.crc_errors += 1
            if start is None:
                self._after_good = False
                pos += 1
                self.bytes_discarded += 1
                continue
            if self._hunting:
                self._hunting = False
                self.resyncs += 1
            self.shared_bytes += pos - start
            out.append(decode(bytes(buffer[start : start + FRAME_SIZE]), verify_crc=False))
            self.frames += 1
            self._after_good = True
            pos = start + FRAME_SIZE
            lookback = MAX_SHARED_BYTES
        keep = min(MAX_SHARED_BYTES, pos) if self._after_good else 0
        del buffer[: pos - keep]
        self._kept = keep
        return out

    def _take_aligned(self, frame: bytes) -> Message:
        """The one good frame fed into a reader holding no pending byte (what feed would do)."""
        message = decode(frame, verify_crc=False)
        if self._hunting:
            self._hunting = False
            self.resyncs += 1
        self.frames += 1
        self._after_good = True
        self._buffer[:] = frame[FRAME_SIZE - MAX_SHARED_BYTES :]
        self._kept = MAX_SHARED_BYTES
        return message

    def clear(self) -> int:
        """Discard buffered bytes (after a timeout, say); return how many were pending."""
        dropped = self.pending
        self.bytes_discarded += dropped
        self._buffer.clear()
        self._kept = 0
        self._after_good = False
        self._hunting = False
        return dropped
