"""`RotatingWriter`: MCAP files in one directory, small chunks, rotation, a disk quota.

Not thread-safe: the recorder's own thread is its only caller. Chunks are small (16 KiB) and
`flush()` closes the open chunk, so a file cut short (SIGKILL, power) stays readable by a
non-seeking reader up to its last flush.
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import IO, Any

from mcap.writer import CompressionType, Writer

from p3dx_web.recording.channels import Record, channel_specs
from p3dx_web.recording.files import enforce_quota, file_name

CHUNK_SIZE = 16 * 1024
"""bytes of messages per chunk: a killed file loses at most the open one (< 1 s at 50 Hz)."""
PROFILE = "p3dx"
METADATA_NAME = "p3dx-web"

Opener = Callable[[Path], IO[bytes]]


def _open(path: Path) -> IO[bytes]:
    return path.open("xb")


class RotatingWriter:
    """Write records to `<dir>/p3dx-<start>.mcap`, a new file past max_bytes or max_seconds."""

    def __init__(self, directory: Path, *, metadata: dict[str, str], max_bytes: int,
                 max_seconds: float, quota: int, chunk_size: int = CHUNK_SIZE,
                 opener: Opener = _open,
                 preamble: Callable[[float], Iterable[Record]] | None = None) -> None:
        self.directory = directory
        self.metadata = metadata
        self.max_bytes = max_bytes
        self.max_seconds = max_seconds
        self.quota = quota
        self.chunk_size = chunk_size
        self.opener = opener
        self._preamble = preamble
        """Records that open every file (the accepted configuration), so each stands alone."""
        self.path: Path | None = None
        self.files: list[str] = []
        self.deleted: list[str] = []
        self._stream: IO[bytes] | None = None
        self._writer: Writer | None = None
        self._channels: dict[str, int] = {}
        self._started = 0.0
        self.messages = 0

    def write(self, record: Record) -> None:
        """Add one message, opening or rotating the file first when due."""
        topic, stamp, data = record
        if self._writer is None:
            self._open(stamp)
        elif self._due(stamp):
            self.finish()
            self._open(stamp)
        self._add(topic, stamp, data)

    def _add(self, topic: str, stamp: float, data: bytes) -> None:
        assert self._writer is not None
        ns = int(stamp * 1e9)
        self._writer.add_message(self._channels[topic], log_time=ns, data=data, publish_time=ns)
        self.messages += 1

    def _due(self, stamp: float) -> bool:
        assert self._stream is not None
        return (self._stream.tell() >= self.max_bytes
                or stamp - self._started >= self.max_seconds)

    def _open(self, stamp: float) -> None:
        self.directory.mkdir(parents=True, exist_ok=True)
        path = self.directory / file_name(stamp, self.directory)
        self._stream = self.opener(path)
        self.path, self._started = path, stamp
        self.files.append(path.name)
        writer = Writer(self._stream, chunk_size=self.chunk_size,
                        compression=CompressionType.ZSTD)
        writer.start(profile=PROFILE, library=f"{METADATA_NAME} (mcap python)")
        schemas: dict[str, int] = {}
        self._channels = {}
        for spec in channel_specs():
            if spec.schema_name not in schemas:
                schemas[spec.schema_name] = writer.register_schema(
                    spec.schema_name, spec.schema_encoding, spec.schema_data)
            self._channels[spec.topic] = writer.register_channel(
                spec.topic, spec.message_encoding, schemas[spec.schema_name])
        writer.add_metadata(METADATA_NAME, self.metadata)
        self._writer = writer
        for topic, when, data in (self._preamble(stamp) if self._preamble else ()):
            self._add(topic, when, data)
        self.deleted += enforce_quota(self.directory, self.quota, keep=path)

    def flush(self) -> None:
        """Close the open chunk and push everything to the OS (a SIGKILL keeps it)."""
        if self._writer is not None:
            self._writer.flush()
            self.deleted += enforce_quota(self.directory, self.quota, keep=self.path)

    def finish(self) -> None:
        """Write the summary and close the file (raises on a write error; the file is closed)."""
        writer, stream = self._writer, self._stream
        self._writer = self._stream = None
        if writer is None or stream is None:
            return
        try:
            writer.finish()
        finally:
            stream.close()

    def abandon(self) -> None:
        """Close the file without its summary, after a write error (best effort, never raises)."""
        stream = self._stream
        self._writer = self._stream = None
        if stream is not None:
            with contextlib.suppress(OSError):
                stream.close()


def metadata_of(version: str, settings: dict[str, Any], url: str,
                geometry: dict[str, Any]) -> dict[str, str]:
    """The metadata record: string values (MCAP's rule); settings without the token."""
    safe = {k: v for k, v in settings.items() if k != "token"}
    return {"version": version, "settings": json.dumps(safe, default=str), "serial_url": url,
            "geometry": json.dumps(geometry)}
