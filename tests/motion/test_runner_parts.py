"""The runner's pure parts: the pose it reads from an odometry message, jumps, the schemas."""

from __future__ import annotations

import math

import pytest
from pydantic import TypeAdapter, ValidationError

from p3dx_web.core.schemas import MotionRequest
from p3dx_web.core.types import Pose
from p3dx_web.motion.runner import HeadingUnwrapper, MotionRunner, pose_of


def message(x: float, y: float, theta: float, unwrapped: float | None = None) -> dict:
    pose = {"x": x, "y": y, "theta": theta}
    if unwrapped is not None:
        pose["theta_unwrapped"] = unwrapped
    return {"pose": pose}


def test_the_unwrapped_heading_is_used_when_the_message_has_one() -> None:
    unwrap = HeadingUnwrapper()
    assert pose_of(message(1.0, 2.0, 0.5, 0.5 + 4 * math.pi), unwrap) == Pose(
        1.0, 2.0, pytest.approx(0.5 + 4 * math.pi))


def test_a_wrapped_heading_is_unwrapped_across_the_seam() -> None:
    unwrap = HeadingUnwrapper()
    headings = [pose_of(message(0, 0, t), unwrap).theta for t in (3.0, -3.0, -2.0, 3.1, 2.0)]
    assert headings == pytest.approx([3.0, 2 * math.pi - 3.0, 2 * math.pi - 2.0,
                                      3.1, 2.0])


@pytest.mark.parametrize(("after", "dt", "jumped"), [
    (Pose(0.02, 0.0, 0.0), 0.02, False),   # 1 m/s
    (Pose(0.3, 0.0, 0.0), 0.02, True),     # 15 m/s: a reset or a glitch
    (Pose(0.0, 0.0, 0.2), 0.02, False),    # 10 rad/s within the slack
    (Pose(0.0, 0.0, 1.0), 0.02, True),
    (Pose(2.0, 0.0, 0.0), 1.0, False),     # a long gap may cover ground
])
def test_jumps(after: Pose, dt: float, jumped: bool) -> None:
    assert MotionRunner._jumped(Pose(0.0, 0.0, 0.0), after, dt) is jumped


REQUEST = TypeAdapter(MotionRequest)


@pytest.mark.parametrize("body", [
    {"kind": "drive", "distance": -1.5},
    {"kind": "turn", "angle": 2 * math.pi, "max_angular": 1.0},
    {"kind": "goto", "x": 1, "y": -1},
    {"kind": "goto", "x": 1.0, "y": 1.0, "theta": None},
    {"kind": "path", "waypoints": [[1.0, 0.0], [1.0, 1.0]], "max_linear": 0.3},
])
def test_good_bodies(body: dict) -> None:
    assert REQUEST.validate_python(body).kind == body["kind"]


@pytest.mark.parametrize("body", [
    {"kind": "drive", "distance": math.nan},
    {"kind": "drive", "distance": math.inf},
    {"kind": "drive", "distance": 101.0},
    {"kind": "turn", "angle": 1e9},
    {"kind": "goto", "x": 1.0},
    {"kind": "path", "waypoints": []},
    {"kind": "path", "waypoints": [[0.0, 0.0], [99.0, 0.0], [-99.0, 0.0]]},
    {"kind": "path", "waypoints": [[1.0]]},
    {"kind": "drive", "distance": 1.0, "max_linear": 0.0},
    {"kind": "drive", "distance": True},
    {"kind": "spin", "angle": 1.0},
])
def test_bad_bodies(body: dict) -> None:
    with pytest.raises(ValidationError):
        REQUEST.validate_python(body)
