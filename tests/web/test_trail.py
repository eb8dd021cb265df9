"""The pure pose trail: decimation by distance and turn, chunking, the length bound, clear."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from p3dx_web.scene.trail import PoseTrail, TrailChanges


def all_points(trail: PoseTrail) -> list[tuple[float, float]]:
    """The polyline the chunks draw, shared chunk boundaries counted once."""
    points: list[tuple[float, float]] = []
    for index, chunk_id in enumerate(trail.chunk_ids):
        chunk = [(float(x), float(y)) for x, y in trail.chunk_points(chunk_id)]
        points.extend(chunk if index == 0 else chunk[1:])
    return points


def test_first_pose_is_always_kept() -> None:
    trail = PoseTrail()
    assert trail.add(0.3, -0.2, 1.0) is True
    assert trail.point_count == 1
    assert trail.last_point == (0.3, -0.2)


def test_moves_under_min_distance_are_dropped_and_at_it_kept() -> None:
    trail = PoseTrail(min_distance=0.01)
    trail.add(0.0, 0.0, 0.0)
    assert trail.add(0.009, 0.0, 0.0) is False
    assert trail.add(0.0, 0.0099, 0.0) is False
    assert trail.add(0.0, 0.0101, 0.0) is True
    # The distance is measured from the last *kept* point, not the last offered one.
    assert trail.add(0.0, 0.0151, 0.0) is False
    assert trail.add(0.0, 0.0202, 0.0) is True
    assert all_points(trail) == [(0.0, 0.0), (0.0, 0.0101), (0.0, 0.0202)]


def test_turn_keeps_a_point_only_while_moving() -> None:
    trail = PoseTrail(min_distance=0.01, min_turn=math.radians(2.0))
    trail.add(0.0, 0.0, 0.0)
    # On the spot: however far it spins, nothing is added.
    for step in range(1, 50):
        assert trail.add(0.0, 0.0, math.radians(10.0 * step)) is False
    # A tight arc: 2 mm of travel with a 3° turn is kept, with a 1° turn it is not.
    assert trail.add(0.002, 0.0, math.radians(1.0)) is False
    assert trail.add(0.002, 0.0, math.radians(3.0)) is True
    assert trail.point_count == 2


def test_turn_is_measured_across_the_pi_wrap() -> None:
    trail = PoseTrail(min_distance=0.01, min_turn=math.radians(2.0))
    trail.add(0.0, 0.0, math.pi - 0.005)
    # From just under +π to just over −π is a 0.6° turn, not a 359° one.
    assert trail.add(0.005, 0.0, -math.pi + 0.005) is False


def test_points_are_grouped_into_chunks_sharing_their_boundary_point() -> None:
    trail = PoseTrail(min_distance=0.01, chunk_size=4, max_chunks=10)
    for i in range(10):
        trail.add(float(i), 0.0, 0.0)
    assert trail.chunk_ids == [0, 1, 2]
    first, second, third = (trail.chunk_points(c) for c in trail.chunk_ids)
    assert first[:, 0].tolist() == [0.0, 1.0, 2.0, 3.0, 4.0]
    assert second[:, 0].tolist() == [4.0, 5.0, 6.0, 7.0, 8.0]
    assert third[:, 0].tolist() == [8.0, 9.0]
    assert trail.point_count == 10
    assert all_points(trail) == [(float(i), 0.0) for i in range(10)]


def test_chunk_segments_are_viser_line_segments() -> None:
    trail = PoseTrail(chunk_size=4)
    for i in range(3):
        trail.add(float(i), 2.0 * i, 0.0)
    segments = trail.chunk_segments(0, z=0.25)
    assert segments.shape == (2, 2, 3)
    assert segments.dtype == np.float32
    np.testing.assert_array_equal(segments[0], [[0, 0, 0.25], [1, 2, 0.25]])
    np.testing.assert_array_equal(segments[1], [[1, 2, 0.25], [2, 4, 0.25]])
    # A lone point is a chunk with no segments yet.
    lone = PoseTrail()
    lone.add(1.0, 1.0, 0.0)
    assert lone.chunk_segments(0).shape == (0, 2, 3)


def test_only_the_growing_chunk_is_reported_changed() -> None:
    trail = PoseTrail(chunk_size=3)
    for i in range(4):  # fills chunk 0 (4 points = 3 segments)
        trail.add(float(i), 0.0, 0.0)
    assert trail.take_changes() == TrailChanges(updated=(0,), removed=())
    trail.add(4.0, 0.0, 0.0)  # starts chunk 1; chunk 0 is complete and left alone
    assert trail.take_changes() == TrailChanges(updated=(1,), removed=())
    trail.add(5.0, 0.0, 0.0)
    trail.add(5.001, 0.0, 0.0)  # decimated away
    assert trail.take_changes() == TrailChanges(updated=(1,), removed=())
    assert trail.take_changes() == TrailChanges(updated=(), removed=())


def test_length_is_bounded_by_dropping_the_oldest_chunks() -> None:
    trail = PoseTrail(chunk_size=5, max_chunks=3)
    for i in range(100):
        trail.add(float(i), 0.0, 0.0)
    assert len(trail.chunk_ids) == 3
    assert trail.point_count <= 3 * 5 + 1
    assert all_points(trail)[-1] == (99.0, 0.0)
    changes = trail.take_changes()
    newest = trail.chunk_ids[-1]
    # Nothing was taken yet: the kept chunks are all due, in their final state...
    assert changes.updated == tuple(trail.chunk_ids) == (newest - 2, newest - 1, newest)
    # ...and every chunk started and dropped is reported removed (never updated), oldest first.
    assert changes.removed == tuple(range(newest - 2))


def test_clear_forgets_everything_and_never_reuses_ids() -> None:
    trail = PoseTrail(chunk_size=2)
    for i in range(5):
        trail.add(float(i), 0.0, 0.0)
    kept = trail.chunk_ids
    trail.take_changes()
    trail.clear()
    assert trail.chunk_ids == []
    assert trail.point_count == 0
    assert trail.last_point is None
    assert trail.take_changes() == TrailChanges(updated=(), removed=tuple(kept))
    # After a clear the very next pose is kept, even if it is where the robot was.
    assert trail.add(4.0, 0.0, 0.0) is True
    assert trail.chunk_ids == [max(kept) + 1]
    with pytest.raises(KeyError):
        trail.chunk_points(kept[0])


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_pose_is_refused_and_changes_nothing(bad: float) -> None:
    trail = PoseTrail()
    trail.add(0.0, 0.0, 0.0)
    trail.take_changes()
    for pose in ((bad, 1.0, 0.0), (1.0, bad, 0.0), (1.0, 1.0, bad)):
        with pytest.raises(ValueError, match="finite"):
            trail.add(*pose)
    assert all_points(trail) == [(0.0, 0.0)]
    assert trail.take_changes() == TrailChanges(updated=(), removed=())
    assert trail.add(0.005, 0.0, 0.0) is False  # decimation still measured from (0, 0)


@pytest.mark.parametrize(
    "kwargs",
    [{"min_distance": 0.0}, {"min_distance": math.nan}, {"min_turn": -1.0},
     {"chunk_size": 0}, {"max_chunks": 0}],
)
def test_bad_settings_are_refused(kwargs: dict[str, float]) -> None:
    with pytest.raises(ValueError):
        PoseTrail(**kwargs)  # type: ignore[arg-type]


poses = st.lists(
    st.tuples(st.floats(-5, 5), st.floats(-5, 5), st.floats(-10, 10)), max_size=300)


@settings(max_examples=60, deadline=None)
@given(poses=poses, chunk_size=st.integers(1, 8), max_chunks=st.integers(1, 6))
def test_property_chunks_draw_exactly_the_kept_points(
    poses: list[tuple[float, float, float]], chunk_size: int, max_chunks: int,
) -> None:
    trail = PoseTrail(min_distance=0.05, chunk_size=chunk_size, max_chunks=max_chunks)
    kept = [(x, y) for x, y, theta in poses if trail.add(x, y, theta)]
    drawn = all_points(trail)
    assert len(trail.chunk_ids) <= max_chunks
    assert drawn == kept[len(kept) - len(drawn):]  # the newest kept points, in order
    assert trail.point_count == len(drawn)
    for chunk_id in trail.chunk_ids:
        assert 1 <= len(trail.chunk_points(chunk_id)) <= chunk_size + 1
    for (x0, y0), (x1, y1) in itertools.pairwise(kept):
        assert math.hypot(x1 - x0, y1 - y0) >= 0.05 / 10.0
