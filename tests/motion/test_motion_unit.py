"""The motion planners and trackers, pure: against a lagging unicycle through the real arbiter."""

from __future__ import annotations

import ast
import itertools
import math
from pathlib import Path

import pytest

from p3dx_web.core.types import ZERO, Pose
from p3dx_web.motion.base import (
    NO_PROGRESS_TIMEOUT,
    Axis,
    Limits,
    MotionState,
    angle_to,
    approach_speed,
)
from p3dx_web.motion.moves import Drive, GoTo, Turn
from p3dx_web.motion.pursuit import FollowPath, Polyline
from tests.motion.kinematics import LIMITS, Plant, simulate

PLANTS = {
    "ideal": lambda: Plant(lag=0.0, gain=1.0, delay_steps=0),
    "lagging": Plant,
    "sluggish": lambda: Plant(lag=0.1, gain=0.9, delay_steps=3),
}
OVERSHOOT = {"ideal": (0.006, math.radians(0.5)), "lagging": (0.006, math.radians(0.5)),
             "sluggish": (0.03, math.radians(3.5))}
"""How far past the goal (m, rad) each plant may roll: twice the lag assumed rolls further."""
AXIS = Axis(limit=1.0, accel=2.0, tolerance=0.01, accept=0.02, creep=0.05, latency=0.0)


def test_approach_speed_ramps_cruises_brakes_and_stops() -> None:
    assert approach_speed(10.0, 0.0, 0.1, AXIS) == pytest.approx(0.2)  # ramp: accel·dt
    assert approach_speed(10.0, 0.95, 0.1, AXIS) == pytest.approx(1.0)  # capped at the limit
    assert approach_speed(0.25, 1.0, 0.1, AXIS) == pytest.approx(1.0)  # √(2·2·0.25) = 1
    assert approach_speed(0.04, 1.0, 0.1, AXIS) == pytest.approx(0.4)  # braking
    assert approach_speed(0.005, 0.3, 0.1, AXIS) == 0.0  # within tolerance
    assert approach_speed(0.0101, 0.0, 1.0, AXIS) >= AXIS.creep  # never stalls short
    assert approach_speed(-10.0, 0.0, 0.1, AXIS) == pytest.approx(-0.2)  # backwards
    assert approach_speed(-10.0, 0.5, 0.1, AXIS) == pytest.approx(-0.2)  # reversal from rest


def test_latency_brakes_earlier() -> None:
    lagging = Axis(limit=1.0, accel=2.0, tolerance=0.01, accept=0.02, creep=0.05, latency=0.1)
    assert approach_speed(0.25, 1.0, 0.1, lagging) < approach_speed(0.25, 1.0, 0.1, AXIS)


def test_ideal_time_trapezoid_and_triangle() -> None:
    assert AXIS.ideal_time(2.0) == pytest.approx(2.0 / 1.0 + 1.0 / 2.0)  # cruises
    assert AXIS.ideal_time(0.125) == pytest.approx(0.5)  # triangle: 2·√(d/a)
    assert AXIS.ideal_time(-2.0) == AXIS.ideal_time(2.0)


def test_angle_to_is_the_short_way_round() -> None:
    assert angle_to(10 * math.pi, 0.1) == pytest.approx(10 * math.pi + 0.1)
    assert angle_to(-0.2, math.pi - 0.1) == pytest.approx(-math.pi - 0.1)


def test_tighter_limits() -> None:
    tight = LIMITS.tighter(0.2, None)
    assert (tight.linear, tight.angular) == (0.2, LIMITS.angular)
    assert LIMITS.tighter(5.0, 9.0) == LIMITS


def _within_limits(run_commands: list, limits: Limits, period: float = 0.02) -> None:
    for before, after in itertools.pairwise(run_commands):
        assert abs(after.linear) <= limits.linear + 1e-9
        assert abs(after.angular) <= limits.angular + 1e-9
        if abs(after.linear) > abs(before.linear):  # speed-ups are ramped, slow-downs are not
            assert abs(after.linear) - abs(before.linear) <= limits.linear_accel * period + 1e-9


@pytest.mark.parametrize("plant", PLANTS)
@pytest.mark.parametrize("distance", [1.0, -0.4, 0.05, 3.0])
def test_drive_arrives_without_overshoot(plant: str, distance: float) -> None:
    run = simulate(Drive(distance, LIMITS), PLANTS[plant]())
    assert run.motion.state is MotionState.DONE
    end = run.trace[-1]
    assert end.x == pytest.approx(distance, abs=0.006)
    assert abs(end.y) < 1e-6 and abs(end.theta) < 1e-6
    furthest = max(p.x * math.copysign(1.0, distance) for p in run.trace)
    assert furthest <= abs(distance) + OVERSHOOT[plant][0]
    _within_limits(run.commands, LIMITS)
    assert run.motion.report()["progress"] >= 1.0 - 0.006 / abs(distance)


def test_drive_is_near_the_ideal_time_on_an_ideal_robot() -> None:
    """Virtual time, not a timing check: the plan itself wastes little beyond the trapezoid."""
    motion = Drive(2.0, LIMITS)
    run = simulate(motion, PLANTS["ideal"]())
    assert motion.ideal_time() / run.duration > 0.85


def test_drive_holds_the_line_against_a_turning_bias() -> None:
    run = simulate(Drive(2.0, LIMITS), Plant(angular_bias=0.05))
    end = run.trace[-1]
    assert run.motion.state is MotionState.DONE
    assert end.x == pytest.approx(2.0, abs=0.006)
    assert abs(end.y) < 0.01
    assert max(abs(p.y) for p in run.trace) < 0.03


def test_drive_of_nothing_is_done_at_once() -> None:
    motion = Drive(0.0, LIMITS)
    run = simulate(motion)
    assert motion.state is MotionState.DONE and run.duration < 0.5
    assert all(c == ZERO for c in run.commands)


@pytest.mark.parametrize("plant", PLANTS)
@pytest.mark.parametrize("angle", [math.pi / 2, -math.pi / 2, 2 * math.pi, -5 * math.pi, 0.05])
def test_turn_arrives_within_half_a_degree(plant: str, angle: float) -> None:
    run = simulate(Turn(angle, LIMITS), PLANTS[plant]())
    assert run.motion.state is MotionState.DONE
    end = run.trace[-1]
    assert end.theta == pytest.approx(angle, abs=math.radians(0.5))
    assert math.hypot(end.x, end.y) < 1e-9
    furthest = max(p.theta * math.copysign(1.0, angle) for p in run.trace)
    assert furthest <= abs(angle) + OVERSHOOT[plant][1]
    _within_limits(run.commands, LIMITS)


def test_turn_starts_from_an_unwrapped_heading() -> None:
    plant = Plant(theta=7 * math.pi)
    run = simulate(Turn(math.pi / 2, LIMITS), plant)
    assert run.trace[-1].theta == pytest.approx(7.5 * math.pi, abs=0.01)


@pytest.mark.parametrize("plant", PLANTS)
@pytest.mark.parametrize(("x", "y", "theta"), [(1.0, 1.0, 0.0), (-1.0, 0.5, None),
                                               (0.0, -2.0, math.pi), (0.3, 0.0, -math.pi / 2)])
def test_goto_reaches_the_pose(plant: str, x: float, y: float, theta: float | None) -> None:
    motion = GoTo(x, y, theta, LIMITS)
    run = simulate(motion, PLANTS[plant]())
    assert motion.state is MotionState.DONE
    end = run.trace[-1]
    assert math.hypot(end.x - x, end.y - y) < (0.03 if plant == "sluggish" else 0.02)
    if theta is not None:
        assert abs(math.remainder(end.theta - theta, math.tau)) < math.radians(1)
    _within_limits(run.commands, LIMITS)
    assert motion.report()["remaining_distance"] < 0.03


def test_goto_where_it_stands_only_turns() -> None:
    motion = GoTo(0.0, 0.0, 1.0, LIMITS)
    run = simulate(motion)
    assert motion.state is MotionState.DONE
    assert run.trace[-1].theta == pytest.approx(1.0, abs=0.01)
    assert max(abs(c.linear) for c in run.commands) == 0.0


SQUARE = [(1.0, 0.0), (1.0, 1.0), (0.0, 1.0), (0.0, 0.0)]
PATHS = {
    "square": SQUARE,
    "zigzag": [(0.5, 0.3), (1.0, -0.3), (1.5, 0.3), (2.0, 0.0)],
    "behind": [(-1.0, 0.0), (-1.0, 1.0)],
    "hairpin": [(1.0, 0.0), (0.0, 0.1)],
    "one point": [(0.5, 0.5)],
    "repeats": [(0.5, 0.0), (0.5, 0.0), (1.0, 0.0)],
}


@pytest.mark.parametrize("plant", PLANTS)
@pytest.mark.parametrize("name", PATHS)
def test_path_passes_every_waypoint(plant: str, name: str) -> None:
    waypoints = PATHS[name]
    motion = FollowPath(waypoints, LIMITS)
    run = simulate(motion, PLANTS[plant]())
    assert motion.state is MotionState.DONE
    for x, y in waypoints:
        assert min(math.hypot(p.x - x, p.y - y) for p in run.trace) < 0.05, (x, y)
    end = run.trace[-1]
    assert math.hypot(end.x - waypoints[-1][0], end.y - waypoints[-1][1]) < 0.01
    _within_limits(run.commands, LIMITS)
    assert max(motion.closest) < 0.05


def test_polyline_projects_and_extends() -> None:
    line = Polyline([(0.0, 0.0), (1.0, 0.0), (1.0, 1.0)])
    assert line.length == 2.0
    assert line.project(0.5, 0.2, 0) == (pytest.approx(0.5), 0)
    assert line.project(1.1, 0.5, 0) == (pytest.approx(1.5), 1)
    assert line.point_at(2.5) == (pytest.approx(1.0), pytest.approx(1.5))
    assert line.corner_angle(1) == pytest.approx(math.pi / 2)


@pytest.mark.parametrize("motion", [Drive(1.0, LIMITS), Turn(1.0, LIMITS),
                                    GoTo(1.0, 0.0, None, LIMITS),
                                    FollowPath([(1.0, 0.0)], LIMITS)])
def test_a_stuck_robot_fails_after_the_no_progress_timeout(motion) -> None:
    run = simulate(motion, Plant(gain=0.0))
    assert motion.state is MotionState.FAILED
    assert "no progress" in (motion.reason or "")
    assert NO_PROGRESS_TIMEOUT < run.duration < NO_PROGRESS_TIMEOUT + 1.0


def test_an_ended_motion_commands_zero() -> None:
    motion = Drive(1.0, LIMITS)
    assert motion.step(Pose(0, 0, 0), 0.0) == ZERO  # the first step: nothing ramped yet
    assert motion.step(Pose(0, 0, 0), 0.1).linear > 0.0
    motion.end(MotionState.CANCELLED, "test")
    motion.end(MotionState.FAILED, "later")  # the first end stands
    assert motion.step(Pose(0, 0, 0), 0.2) == ZERO
    assert (motion.state, motion.reason) == (MotionState.CANCELLED, "test")


def test_the_planners_are_pure() -> None:
    """Standard library and the shared value types only: no I/O, no clock, no asyncio."""
    allowed = {"__future__", "math", "dataclasses", "enum", "typing", "collections.abc",
               "itertools", "p3dx_web.core.types", "p3dx_web.motion.base"}
    root = Path(__file__).resolve().parents[2] / "p3dx_web" / "motion"
    for name in ("base.py", "moves.py", "pursuit.py"):
        tree = ast.parse((root / name).read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                assert {a.name for a in node.names} <= allowed, name
            elif isinstance(node, ast.ImportFrom):
                assert (node.module or "") in allowed, (name, node.module)
