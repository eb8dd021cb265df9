"""Follow a path of waypoints with pure pursuit (Coulter 1992), speed planned along the path.

The path is the polyline from where the robot stands through the waypoints. Each step the
robot steers on the arc through a look-ahead point on the path (curvature 2·y/L² in its own
frame); the look-ahead grows with speed, so corners are cut less when taken slowly. The
speed is the least of: the limit, a brake to stop on the last waypoint, a brake to each
corner's speed (sharper corners slower), and what keeps the arc's angular speed in bounds.
A robot facing far off the path turns in place first. The last stretch is a `LineTracker`
along the last segment, so it stops on the last waypoint like a drive does.
"""

from __future__ import annotations

import itertools
import math
from typing import Any

from p3dx_web.core.types import ZERO, Pose, Twist
from p3dx_web.motion.base import (
    NO_PROGRESS_TIMEOUT,
    Limits,
    LineTracker,
    MotionState,
    Phase,
    PhasedMotion,
    PhaseFactory,
    Progress,
    Rotation,
    angle_to,
    angular_axis,
    approach_speed,
    linear_axis,
)

LOOKAHEAD_MIN = 0.08
"""m: look-ahead at low speed (also the corner cut's scale)."""
LOOKAHEAD_PER_SPEED = 0.4
"""s: look-ahead grows by this many metres per m/s."""
LOOKAHEAD_MAX = 0.35
SPIN_ABOVE = math.radians(60)
"""rad: a look-ahead point further off the nose than this: stop and turn in place."""
SPIN_UNTIL = math.radians(10)
SHARP_CORNER = math.radians(100)
"""rad: a path turning more than this at a waypoint stops on it and turns in place."""
FINAL_STRETCH = 0.15
"""m: this close to the end (by path length), track the last segment like a drive."""


class Polyline:
    """Points joined by straight segments, with the path length at each point."""

    def __init__(self, points: list[tuple[float, float]]) -> None:
        self.points = points
        self.lengths = [0.0]
        for (ax, ay), (bx, by) in itertools.pairwise(points):
            self.lengths.append(self.lengths[-1] + math.hypot(bx - ax, by - ay))

    @property
    def length(self) -> float:
        """Total length (m)."""
        return self.lengths[-1]

    def project(self, x: float, y: float, segment: int) -> tuple[float, int]:
        """(path length of the nearest point, its segment), searching from segment onward."""
        best = (math.inf, self.lengths[segment], segment)
        for i in range(segment, len(self.points) - 1):
            (ax, ay), (bx, by) = self.points[i], self.points[i + 1]
            span = self.lengths[i + 1] - self.lengths[i]
            t = 0.0 if span == 0 else ((x - ax) * (bx - ax) + (y - ay) * (by - ay)) / span**2
            t = max(0.0, min(1.0, t))
            px, py = ax + t * (bx - ax), ay + t * (by - ay)
            gap = math.hypot(x - px, y - py)
            if gap < best[0] - 1e-9:
                best = (gap, self.lengths[i] + t * span, i)
            elif gap > best[0] + 0.5:
                break  # far beyond the nearest stretch: stop looking
        return best[1], best[2]

    def point_at(self, s: float) -> tuple[float, float]:
        """The point s m along the path; beyond the end, on the last segment's extension."""
        i = 0
        while i < len(self.points) - 2 and self.lengths[i + 1] < s:
            i += 1
        (ax, ay), (bx, by) = self.points[i], self.points[i + 1]
        span = self.lengths[i + 1] - self.lengths[i]
        t = (s - self.lengths[i]) / span if span else 1.0
        return ax + t * (bx - ax), ay + t * (by - ay)

    def corner_angle(self, i: int) -> float:
        """How far the path turns at interior point i (0 straight on, π straight back)."""
        (ax, ay), (bx, by), (cx, cy) = self.points[i - 1], self.points[i], self.points[i + 1]
        return abs(math.remainder(math.atan2(cy - by, cx - bx) - math.atan2(by - ay, bx - ax),
                                  math.tau))


def corner_speed(angle: float, limits: Limits) -> float:
    """Speed at which pure pursuit with the short look-ahead takes a corner of angle."""
    if angle < 1e-3:
        return limits.linear
    curvature = 2.0 * math.sin(min(angle, math.pi / 2) / 2.0) / LOOKAHEAD_MIN
    return min(limits.linear, 0.5 * limits.angular / curvature)


class Pursuit:
    """Pure pursuit along a Polyline up to FINAL_STRETCH before its end."""

    def __init__(self, path: Polyline, limits: Limits) -> None:
        self.path, self.limits = path, limits
        self.axis = linear_axis(limits)
        self.s, self.segment = 0.0, 0
        self.linear = 0.0
        self.angular = 0.0
        self.corners = [(path.lengths[i], corner_speed(path.corner_angle(i), limits))
                        for i in range(1, len(path.points) - 1)]

    def stop(self) -> None:
        """Forget the speeds last commanded."""
        self.linear = self.angular = 0.0

    def remaining(self, pose: Pose) -> float:
        """Path length left before the final stretch (its tolerance ends this phase)."""
        self.s, self.segment = self.path.project(pose.x, pose.y, self.segment)
        return max(0.0, self.path.length - FINAL_STRETCH - self.s)

    def bearing(self, pose: Pose) -> float:
        """Angle of the look-ahead point off the robot's nose (rad, CCW positive)."""
        tx, ty = self._target(pose)
        return math.remainder(math.atan2(ty - pose.y, tx - pose.x) - pose.theta, math.tau)

    def _target(self, pose: Pose) -> tuple[float, float]:
        lookahead = max(LOOKAHEAD_MIN, min(LOOKAHEAD_MAX, LOOKAHEAD_PER_SPEED * abs(self.linear)))
        return self.path.point_at(self.s + lookahead)

    def twist(self, pose: Pose, dt: float) -> Twist:
        """The pursuit arc at the planned speed."""
        tx, ty = self._target(pose)
        dx, dy = tx - pose.x, ty - pose.y
        c, s = math.cos(pose.theta), math.sin(pose.theta)
        ahead, left = c * dx + s * dy, -s * dx + c * dy
        curvature = 2.0 * left / max(1e-6, ahead * ahead + left * left)
        to_end = self.path.length - self.s
        speed = approach_speed(to_end, self.linear, dt, self.axis)
        brake = 2.0 * self.limits.linear_accel
        for at, v_corner in self.corners:
            if at > self.s:
                speed = min(speed, math.sqrt(v_corner**2 + brake * 0.8 * (at - self.s)))
        if abs(curvature) > 1e-9:
            reachable = abs(self.angular) + self.limits.angular_accel * max(dt, 0.02)
            speed = min(speed, min(self.limits.angular, reachable) / abs(curvature))
        self.linear = max(speed, self.axis.creep)
        self.angular = self.linear * curvature
        return Twist(self.linear, self.angular)


def split_at_sharp_corners(points: list[tuple[float, float]]) -> list[Polyline]:
    """The path as legs, split where it turns by more than SHARP_CORNER (stopped and spun)."""
    legs, current = [], [points[0]]
    for i in range(1, len(points)):
        current.append(points[i])
        if i < len(points) - 1 and Polyline(points[i - 1:i + 2]).corner_angle(1) > SHARP_CORNER:
            legs.append(Polyline(current))
            current = [points[i]]
    legs.append(Polyline(current))
    return legs


class FollowPath(PhasedMotion):
    """Follow waypoints [(x, y), ...] in order from where the robot stands; stop on the last."""

    kind = "path"

    def __init__(self, waypoints: list[tuple[float, float]], limits: Limits) -> None:
        super().__init__(limits)
        self.waypoints = list(waypoints)
        self.path: Polyline | None = None
        self.legs: list[Polyline] = []
        self.closest = [math.inf] * len(self.waypoints)
        """Closest the robot came to each waypoint so far (m)."""
        self._along, self._segment = 0.0, 0
        """Where on the whole path the robot is (m along it, segment)."""
        self._spin: Progress | None = None
        """Set while turning in place off the path (its own progress watch)."""

    def _plan(self, pose: Pose) -> list[PhaseFactory]:
        points = [(pose.x, pose.y)]
        for point in self.waypoints:
            if math.dist(point, points[-1]) > 1e-6:
                points.append(point)
        if len(points) < 2:
            return []
        self.path = Polyline(points)
        self.legs = split_at_sharp_corners(points)
        factories: list[PhaseFactory] = []
        for number, leg in enumerate(self.legs):
            factories += self._leg(leg, last=number == len(self.legs) - 1)
        return factories

    def _leg(self, leg: Polyline, last: bool) -> list[PhaseFactory]:
        """Face the leg, pursue it, stop on its end (and settle there if it is the last)."""
        pursuit = Pursuit(leg, self.limits)

        def face(at: Pose) -> Phase | None:
            off = math.remainder(math.atan2(leg.points[1][1] - at.y, leg.points[1][0] - at.x)
                                 - at.theta, math.tau)
            if leg.length > FINAL_STRETCH:
                off = pursuit.bearing(at)
            if abs(off) <= SPIN_ABOVE:
                return None
            return Phase(Rotation(at.theta + off, self.limits), SPIN_UNTIL, settle=False,
                         progress_step=0.01)

        def pursue(at: Pose) -> Phase | None:
            if leg.length <= FINAL_STRETCH:
                return None
            return Phase(pursuit, 0.0, settle=False, progress_step=0.005)

        def finish(at: Pose) -> Phase:
            (ax, ay), (bx, by) = leg.points[-2], leg.points[-1]
            heading = angle_to(at.theta, math.atan2(by - ay, bx - ax))
            ux, uy = math.cos(heading), math.sin(heading)
            along = (bx - at.x) * ux + (by - at.y) * uy
            start = Pose(bx - along * ux, by - along * uy, at.theta)
            line = LineTracker(start, heading, along, self.limits)
            line.linear = pursuit.linear
            return Phase(line, line.axis.tolerance if last else FINAL_STRETCH / 10,
                         settle=last, progress_step=0.005, accept=line.axis.accept)

        return [face, pursue, finish]

    def _track(self, pose: Pose, now: float, dt: float) -> Twist:
        for i, (x, y) in enumerate(self.waypoints):
            self.closest[i] = min(self.closest[i], math.hypot(pose.x - x, pose.y - y))
        if self.path is not None:
            self._along, self._segment = self.path.project(pose.x, pose.y, self._segment)
        phase = self.phase
        if phase is not None and isinstance(phase.tracker, Pursuit):
            pursuit = phase.tracker
            pursuit.remaining(pose)  # where on the path the robot is now
            off = abs(pursuit.bearing(pose))
            if self._spin is None and off > SPIN_ABOVE:
                self._spin = Progress(0.01)
            elif self._spin is not None and off < SPIN_UNTIL:
                self._spin = None
                phase.progress = Progress(phase.progress.step)  # the spin made no path progress
            if self._spin is not None:
                return self._turn_in_place(pose, now, dt, pursuit, self._spin)
        return super()._track(pose, now, dt)

    def _turn_in_place(self, pose: Pose, now: float, dt: float, pursuit: Pursuit,
                       progress: Progress) -> Twist:
        """Far off the path mid-way (a hairpin): turn in place toward the look-ahead point."""
        pursuit.linear = 0.0
        off = pursuit.bearing(pose)
        if progress.stalled(abs(off), now):
            self.end(MotionState.FAILED, f"no progress for {NO_PROGRESS_TIMEOUT:g} s", now)
            return ZERO
        pursuit.angular = approach_speed(off, pursuit.angular, dt, angular_axis(self.limits))
        return Twist(0.0, pursuit.angular)

    def ideal_time(self) -> float:
        """Rest to rest over the path's length at the limits (corners not counted: a bound)."""
        return linear_axis(self.limits).ideal_time(self.path.length if self.path else 0.0)

    def stop_and_turn_time(self, heading: float) -> float:
        """The plan a robot without a path tracker runs: turn, drive each segment, stop, turn."""
        if self.path is None:
            return 0.0
        drive, turn = linear_axis(self.limits), angular_axis(self.limits)
        total = 0.0
        for (ax, ay), (bx, by) in itertools.pairwise(self.path.points):
            bearing = math.atan2(by - ay, bx - ax)
            total += turn.ideal_time(math.remainder(bearing - heading, math.tau))
            total += drive.ideal_time(math.hypot(bx - ax, by - ay))
            heading = bearing
        return total

    def report(self) -> dict[str, Any]:
        if self.path is None or self.pose is None:
            return {"progress": 0.0, "remaining_distance": None, "remaining_angle": 0.0}
        left = self.path.length - self._along
        done = 1.0 - left / self.path.length if self.path.length else 1.0
        return {"progress": max(0.0, min(1.0, done)), "remaining_distance": left,
                "remaining_angle": 0.0, "closest": list(self.closest)}
