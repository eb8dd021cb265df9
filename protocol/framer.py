"""Host-side framing of the firmware's byte stream, resynchronising after damage."""

from __future__ import annotations

from collections.abc import Iterable

from .codec import FRAME_SIZE, crc_field, decode, frame_crc
from .messages import Message, MessageType

RESPONSE_TYPES = frozenset({MessageType.None_, MessageType.Response})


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
    - bytes that follow a good frame (always kept, never discarded with it).

    Counters: `frames` (yielded), `crc_errors` (aligned windows that did not verify:
    one per damage, not one per slid byte), `resyncs` (times a good frame was found
    again after sliding), `bytes_discarded`.
    """

    def __init__(self, accept: Iterable[int] = RESPONSE_TYPES) -> None:
        """Read frames whose type is in accept; ValueError if accept names no message type."""
        self._accept = frozenset(int(MessageType(t)) for t in accept)
        self._buffer = bytearray()
        self._hunting = False
        self.frames = 0
        self.crc_errors = 0
        self.resyncs = 0
        self.bytes_discarded = 0

    @property
    def pending(self) -> int:
        """Bytes held that do not make a whole frame yet."""
        return len(self._buffer)

    def feed(self, data: bytes) -> list[Message]:
        """Add data; return every message that it completed, oldest first."""
        buffer = self._buffer
        buffer += data
        out: list[Message] = []
        pos = 0
        end = len(buffer) - FRAME_SIZE
        while pos <= end:
            frame = bytes(buffer[pos : pos + FRAME_SIZE])
            if frame[0] in self._accept and crc_field(frame) == frame_crc(frame):
                if self._hunting:
                    self._hunting = False
                    self.resyncs += 1
                out.append(decode(frame, verify_crc=False))
                self.frames += 1
                pos += FRAME_SIZE
            else:
                if not self._hunting:
                    self._hunting = True
                    self.crc_errors += 1
                pos += 1
                self.bytes_discarded += 1
        del buffer[:pos]
        return out

    def clear(self) -> int:
        """Discard buffered bytes (after a timeout, say); return how many."""
        dropped = len(self._buffer)
        self.bytes_discarded += dropped
        self._buffer.clear()
        self._hunting = False
        return dropped
