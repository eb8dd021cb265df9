"""The straight motions: drive a distance, turn an angle, go to a pose (face, drive, orient)."""

from __future__ import annotations

import math
from typing import Any

from p3dx_web.core.types import Pose
from p3dx_web.motion.base import (
    Limits,
    LineTracker,
    Phase,
    PhasedMotion,
    PhaseFactory,
    Rotation,
    angle_to,
    angular_axis,
    linear_axis,
)

FACE_TOLERANCE = 0.03
"""rad: facing the goal this closely is enough to start driving (the line tracker steers)."""
GOTO_NEAR = 0.01
"""m: a goal this close needs no driving, only the final orientation."""


def _report(progress: float, distance: float | None, angle: float | None) -> dict[str, Any]:
    return {"progress": max(0.0, min(1.0, progress)), "remaining_distance": distance,
            "remaining_angle": angle}


class Drive(PhasedMotion):
    """Drive `distance` m along the heading held at the start (negative: backwards)."""

    kind = "drive"

    def __init__(self, distance: float, limits: Limits) -> None:
        super().__init__(limits)
        self.distance = distance
        self.line: LineTracker | None = None

    def _plan(self, pose: Pose) -> list[PhaseFactory]:
        def drive(start: Pose) -> Phase:
            self.line = LineTracker(start, start.theta, self.distance, self.limits)
            return Phase(self.line, self.line.axis.tolerance, settle=True, progress_step=0.005,
                         accept=self.line.axis.accept)
        return [drive]

    def ideal_time(self) -> float:
        return linear_axis(self.limits).ideal_time(self.distance)

    def report(self) -> dict[str, Any]:
        if self.line is None or self.pose is None:
            return _report(0.0, abs(self.distance), 0.0)
        left = self.line.remaining(self.pose)
        done = 1.0 - abs(left) / abs(self.distance) if self.distance else 1.0
        return _report(done, abs(left), 0.0)


class Turn(PhasedMotion):
    """Turn in place by `angle` rad (CCW positive; 2π is a whole turn)."""

    kind = "turn"

    def __init__(self, angle: float, limits: Limits) -> None:
        super().__init__(limits)
        self.angle = angle
        self.rotation: Rotation | None = None

    def _plan(self, pose: Pose) -> list[PhaseFactory]:
        def turn(start: Pose) -> Phase:
            self.rotation = Rotation(start.theta + self.angle, self.limits)
            return Phase(self.rotation, self.rotation.axis.tolerance, settle=True,
                         progress_step=0.01, accept=self.rotation.axis.accept)
        return [turn]

    def ideal_time(self) -> float:
        return angular_axis(self.limits).ideal_time(self.angle)

    def report(self) -> dict[str, Any]:
        if self.rotation is None or self.pose is None:
            return _report(0.0, 0.0, abs(self.angle))
        left = self.rotation.goal - self.pose.theta
        done = 1.0 - abs(left) / abs(self.angle) if self.angle else 1.0
        return _report(done, 0.0, abs(left))


class GoTo(PhasedMotion):
    """Go to (x, y) in the odom frame: face it, drive to it, then turn to theta if given."""

    kind = "goto"

    def __init__(self, x: float, y: float, theta: float | None, limits: Limits) -> None:
        super().__init__(limits)
        self.x, self.y, self.theta = x, y, theta
        self.start: Pose | None = None
        self._plan_legs: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def _plan(self, pose: Pose) -> list[PhaseFactory]:
        self.start = pose
        self._plan_legs = self._legs(pose)
        limits = self.limits

        def face(at: Pose) -> Phase | None:
            if math.hypot(self.x - at.x, self.y - at.y) <= GOTO_NEAR:
                return None
            bearing = angle_to(at.theta, math.atan2(self.y - at.y, self.x - at.x))
            return Phase(Rotation(bearing, limits), FACE_TOLERANCE, settle=False,
                         progress_step=0.01)

        def drive(at: Pose) -> Phase | None:
            length = math.hypot(self.x - at.x, self.y - at.y)
            if length <= GOTO_NEAR:
                return None
            heading = angle_to(at.theta, math.atan2(self.y - at.y, self.x - at.x))
            line = LineTracker(at, heading, length, limits)
            return Phase(line, line.axis.tolerance, settle=self.theta is not None,
                         progress_step=0.005, accept=line.axis.accept)

        def orient(at: Pose) -> Phase | None:
            if self.theta is None:
                return None
            rotation = Rotation(angle_to(at.theta, self.theta), limits)
            return Phase(rotation, rotation.axis.tolerance, settle=True, progress_step=0.01,
                         accept=rotation.axis.accept)

        return [face, drive, orient]

    def _legs(self, pose: Pose) -> tuple[float, float, float]:
        """(first turn, distance, last turn) from pose, for the ideal time and progress."""
        distance = math.hypot(self.x - pose.x, self.y - pose.y)
        if distance <= GOTO_NEAR:
            bearing, first = pose.theta, 0.0
        else:
            bearing = math.atan2(self.y - pose.y, self.x - pose.x)
            first = abs(math.remainder(bearing - pose.theta, math.tau))
        last = 0.0 if self.theta is None else abs(math.remainder(self.theta - bearing, math.tau))
        return first, distance, last

    def ideal_time(self) -> float:
        first, distance, last = self._plan_legs
        turning = angular_axis(self.limits)
        return (turning.ideal_time(first) + linear_axis(self.limits).ideal_time(distance)
                + turning.ideal_time(last))

    def report(self) -> dict[str, Any]:
        pose = self.pose or self.start
        if pose is None:
            return _report(0.0, None, None)
        distance = math.hypot(self.x - pose.x, self.y - pose.y)
        angle = 0.0 if self.theta is None else abs(math.remainder(self.theta - pose.theta,
                                                                 math.tau))
        first, total, last = self._plan_legs
        done = 1.0 - (distance + 0.1 * angle) / max(1e-9, total + 0.1 * (first + last))
        return _report(done if self.running else 1.0, distance, angle)
