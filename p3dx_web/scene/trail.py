"""A robot's pose history as a decimated, bounded polyline in fixed-size chunks (pure, no I/O).

The 3D scene sends each chunk as one line-segment node; only chunks whose points changed
need re-sending, so a long trail costs one small message per update, not the whole history.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt


@dataclass(frozen=True, slots=True)
class TrailChanges:
    """What changed since the last `PoseTrail.take_changes()`: chunk ids to (re)send, to delete."""

    updated: tuple[int, ...]
    removed: tuple[int, ...]


class _Chunk:
    """Up to `capacity` points of the polyline; ids are never reused."""

    __slots__ = ("count", "id", "points")

    def __init__(self, chunk_id: int, capacity: int) -> None:
        self.id = chunk_id
        self.points: npt.NDArray[np.float64] = np.empty((capacity, 2), dtype=np.float64)
        self.count = 0


class PoseTrail:
    """Decimated (x, y) history: a point is kept when the robot moved ≥ `min_distance` metres,
    or turned ≥ `min_turn` radians while moving at least `min_distance / 10`.

    Points are grouped into chunks of `chunk_size` segments; a new chunk starts with the last
    point of the previous one, so the drawn line has no gaps. At most `max_chunks` chunks are
    kept; starting one more drops the oldest. Turning on the spot adds nothing, so a spinning
    robot cannot push real history out of the bound.
    """

    def __init__(
        self,
        *,
        min_distance: float = 0.01,
        min_turn: float = math.radians(2.0),
        chunk_size: int = 200,
        max_chunks: int = 50,
    ) -> None:
        if not (math.isfinite(min_distance) and min_distance > 0.0):
            raise ValueError(f"min_distance must be positive metres, got {min_distance}")
        if not (math.isfinite(min_turn) and min_turn > 0.0):
            raise ValueError(f"min_turn must be a positive number of radians, got {min_turn}")
        if chunk_size < 1:
            raise ValueError(f"chunk_size must be at least 1 segment, got {chunk_size}")
        if max_chunks < 1:
            raise ValueError(f"max_chunks must be at least 1, got {max_chunks}")
        self.min_distance = min_distance
        self.min_turn = min_turn
        self.chunk_size = chunk_size
        self.max_chunks = max_chunks
        self._chunks: list[_Chunk] = []
        self._next_id = 0
        self._last: tuple[float, float, float] | None = None
        self._updated: set[int] = set()
        self._removed: list[int] = []

    def add(self, x: float, y: float, theta: float) -> bool:
        """Offer a pose (metres, radians); True if it was kept as a new trail point."""
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(theta)):
            raise ValueError(f"trail pose must be finite, got x={x}, y={y}, theta={theta}")
        last = self._last
        if last is not None:
            moved = math.hypot(x - last[0], y - last[1])
            turned = abs(math.remainder(theta - last[2], math.tau))
            keep = moved >= self.min_distance or (
                turned >= self.min_turn and moved >= self.min_distance / 10.0
            )
            if not keep:
                return False
        self._append(x, y)
        self._last = (x, y, theta)
        return True

    def _append(self, x: float, y: float) -> None:
        """Put one point at the end, starting a new chunk (and dropping the oldest) when full."""
        chunk = self._chunks[-1] if self._chunks else None
        if chunk is None or chunk.count == self.chunk_size + 1:
            fresh = _Chunk(self._next_id, self.chunk_size + 1)
            self._next_id += 1
            if chunk is not None:
                fresh.points[0] = chunk.points[chunk.count - 1]
                fresh.count = 1
            self._chunks.append(fresh)
            if len(self._chunks) > self.max_chunks:
                oldest = self._chunks.pop(0)
                self._updated.discard(oldest.id)
                self._removed.append(oldest.id)
            chunk = fresh
        chunk.points[chunk.count] = (x, y)
        chunk.count += 1
        self._updated.add(chunk.id)

    def clear(self) -> None:
        """Forget every point; all current chunks are reported as removed."""
        self._removed.extend(chunk.id for chunk in self._chunks)
        self._chunks.clear()
        self._updated.clear()
        self._last = None

    def take_changes(self) -> TrailChanges:
        """Chunks changed and removed since the last call (oldest first), and reset that record."""
        changes = TrailChanges(tuple(sorted(self._updated)), tuple(self._removed))
        self._updated.clear()
        self._removed = []
        return changes

    @property
    def chunk_ids(self) -> list[int]:
        """Ids of the chunks kept, oldest first."""
        return [chunk.id for chunk in self._chunks]

    @property
    def point_count(self) -> int:
        """Distinct trail points kept (a point shared by two chunks counts once)."""
        return sum(chunk.count for chunk in self._chunks) - max(len(self._chunks) - 1, 0)

    @property
    def last_point(self) -> tuple[float, float] | None:
        """The newest trail point, or None if the trail is empty."""
        if not self._chunks:
            return None
        chunk = self._chunks[-1]
        x, y = chunk.points[chunk.count - 1]
        return float(x), float(y)

    def chunk_points(self, chunk_id: int) -> npt.NDArray[np.float64]:
        """A copy of one chunk's points, shape (n, 2); KeyError if the chunk is gone."""
        for chunk in self._chunks:
            if chunk.id == chunk_id:
                return chunk.points[: chunk.count].copy()
        raise KeyError(f"no trail chunk {chunk_id} (kept: {self.chunk_ids})")

    def chunk_segments(self, chunk_id: int, z: float = 0.0) -> npt.NDArray[np.float32]:
        """One chunk as line segments at height `z`, shape (n - 1, 2, 3), as viser wants them."""
        points = self.chunk_points(chunk_id)
        segments = np.empty((max(len(points) - 1, 0), 2, 3), dtype=np.float32)
        segments[:, 0, :2] = points[:-1]
        segments[:, 1, :2] = points[1:]
        segments[:, :, 2] = z
        return segments
