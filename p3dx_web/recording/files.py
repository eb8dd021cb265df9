"""The recording directory: file names by start time, listing, safe look-up, disk quota."""

from __future__ import annotations

import contextlib
import datetime
import re
import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO

from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, make_reader

NAME = re.compile(r"^p3dx-(\d{8}T\d{6}\.\d{3})Z(?:-(\d+))?\.mcap$")
"""p3dx-YYYYmmddTHHMMSS.mmmZ[-n].mcap, UTC start time; nothing else is ever served."""
_STAMP_FORMAT = "%Y%m%dT%H%M%S.%f"


def file_name(start: float, directory: Path) -> str:
    """A new, unused name for a recording starting at unix time start."""
    when = datetime.datetime.fromtimestamp(start, datetime.UTC)
    base = f"p3dx-{when.strftime(_STAMP_FORMAT)[:-3]}Z"
    name, n = f"{base}.mcap", 1
    while (directory / name).exists():
        name, n = f"{base}-{n}.mcap", n + 1
    return name


def start_of(name: str) -> float | None:
    """The unix start time a recording's name carries, None if it is not a recording's name."""
    match = NAME.match(name)
    if match is None:
        return None
    when = datetime.datetime.strptime(match.group(1) + "000", _STAMP_FORMAT)
    return when.replace(tzinfo=datetime.UTC).timestamp()


def recordings(directory: Path) -> list[Path]:
    """Every recording in directory, oldest first (names sort by start time)."""
    try:
        paths = [p for p in directory.iterdir() if NAME.match(p.name) and p.is_file()]
    except FileNotFoundError:
        return []
    return sorted(paths, key=lambda p: (start_of(p.name) or 0.0, p.name))


def find(directory: Path, name: str) -> Path | None:
    """The recording called name in directory, or None: no separators, no '..', no symlinks out."""
    if NAME.match(name) is None:
        return None
    path = directory / name
    try:
        resolved = path.resolve(strict=True)
    except (FileNotFoundError, RuntimeError):
        return None
    if resolved.parent != directory.resolve() or not resolved.is_file():
        return None
    return path


@dataclass(frozen=True)
class RecordingInfo:
    """What the API lists about one file."""

    name: str
    size: int
    start: float
    duration: float
    complete: bool
    """False for the file being written or one cut short (killed, disk full)."""


_cache: dict[tuple[str, int, float], RecordingInfo] = {}


def describe(path: Path) -> RecordingInfo:
    """Size, start and duration from the summary; a file without one is scanned."""
    stat = path.stat()
    key = (str(path), stat.st_size, stat.st_mtime)
    if key in _cache:
        return _cache[key]
    start = start_of(path.name) or stat.st_mtime
    first, last, complete = _span(path)
    if first is not None:
        start = first
    info = RecordingInfo(path.name, stat.st_size, start,
                         max(0.0, (last or start) - start), complete)
    if len(_cache) > 256:
        _cache.clear()
    _cache[key] = info
    return info


def _span(path: Path) -> tuple[float | None, float | None, bool]:
    """(first, last message log time in s, has a summary)."""
    with path.open("rb") as stream:
        try:
            summary = make_reader(stream).get_summary()
        except (McapError, ValueError, OSError, EOFError):
            summary = None
        stats = summary.statistics if summary is not None else None
        if stats is not None and stats.message_count:
            return stats.message_start_time / 1e9, stats.message_end_time / 1e9, True
        stream.seek(0)
        first = last = None
        for _topic, log_time, _data in read_until_cut(stream):
            first = log_time if first is None else first
            last = log_time
    if first is None or last is None:
        return None, None, summary is not None
    return first / 1e9, last / 1e9, summary is not None


def read_until_cut(stream: IO[bytes], topics: list[str] | None = None
                   ) -> Iterator[tuple[str, int, bytes]]:
    """(topic, log time in ns, data) in file order, stopping quietly where a file was cut."""
    reader = NonSeekingReader(stream)
    try:
        for _schema, channel, message in reader.iter_messages(topics, log_time_order=False):
            yield channel.topic, message.log_time, message.data
    except (McapError, ValueError, EOFError, AssertionError, struct.error):
        return  # a cut-short file (killed, disk full): everything before the cut counts


def enforce_quota(directory: Path, quota: int, keep: Path | None = None) -> list[str]:
    """Delete the oldest recordings until the directory's total is within quota; their names."""
    paths = recordings(directory)
    sizes = {}
    for p in paths:
        try:
            sizes[p] = p.stat().st_size
        except FileNotFoundError:
            continue
    total, deleted = sum(sizes.values()), []
    for path in sizes:
        if total <= quota:
            break
        if keep is not None and path == keep:
            continue
        with contextlib.suppress(FileNotFoundError):
            path.unlink()
        total -= sizes[path]
        deleted.append(path.name)
    return deleted
