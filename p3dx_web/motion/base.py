"""Motions the server runs itself: drive a distance, turn an angle, go to a pose (pure).

A motion is fed the host's pose estimate (heading unwrapped) and the time, and answers the
body velocity to command next. No I/O and no clock of its own, so tests run it against a
kinematic model in virtual time. The speed along each axis follows a trapezoid planned
within the limits (`approach_speed`): accelerate, cruise, brake so as to stop on the goal,
leading the measurement by the command's latency so the robot arrives without overshoot.
A motion that makes no progress for `NO_PROGRESS_TIMEOUT` s fails instead of pushing on.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from enum import StrEnum
from typing import Any, Protocol

from p3dx_web.core.types import ZERO, Pose, Twist

NO_PROGRESS_TIMEOUT = 3.0
"""s without getting closer to the goal before a motion fails."""
LATENCY = 0.12
"""s from a command to the robot moving at it (poll period, board PID): the brake leads by it."""
ANGULAR_LATENCY = 0.16
"""s, the same for turning (measured on the faithful emulator: the turn rate lags its command
by about 0.08 s and then settles slowly; the deceleration is three times higher)."""
MAX_LATENCY = 0.5
"""s: the most a phase assumes after coming to rest off its goal again and again."""
SETTLE_TIMEOUT = 1.0
"""s the robot may take to come to rest once within tolerance (it is done then anyway)."""


class MotionState(StrEnum):
    """Where a motion is: running, or why it ended."""

    RUNNING = "running"
    DONE = "done"
    CANCELLED = "cancelled"
    FAILED = "failed"


@dataclass(frozen=True, slots=True)
class Limits:
    """Speed and acceleration bounds a motion plans within (the server's, or tighter)."""

    linear: float
    angular: float
    linear_accel: float
    angular_accel: float

    def tighter(self, linear: float | None, angular: float | None) -> Limits:
        """These limits with the speeds lowered to linear / angular where given."""
        return Limits(min(self.linear, linear or math.inf), min(self.angular, angular or math.inf),
                      self.linear_accel, self.angular_accel)


@dataclass(frozen=True, slots=True)
class Axis:
    """How one degree of freedom approaches its goal: bounds, tolerance and creep speed."""

    limit: float
    accel: float
    tolerance: float
    """Within this of the goal: command zero and let the robot come to rest."""
    accept: float
    """Come to rest within this of the goal: arrived (else it approaches again)."""
    creep: float
    latency: float = LATENCY

    def ideal_time(self, distance: float) -> float:
        """The trapezoid's (or triangle's) duration over distance, from rest to rest."""
        distance = abs(distance)
        if distance * self.accel >= self.limit**2:
            return distance / self.limit + self.limit / self.accel
        return 2.0 * math.sqrt(distance / self.accel)


def approach_speed(remaining: float, current: float, dt: float, axis: Axis) -> float:
    """Signed speed toward a goal `remaining` away: ramp up, cruise, brake to stop on it.

    current is the speed commanded last; the brake allows for the latency (the robot rolls on
    at this speed until the command takes effect); zero once within the tolerance.
    """
    if abs(remaining) <= axis.tolerance:
        return 0.0
    direction = math.copysign(1.0, remaining)
    # the fastest v that still stops on the goal: v·latency + v²/(2·accel) = remaining
    a, lag = axis.accel, axis.latency
    brake = a * (math.sqrt(lag * lag + 2.0 * abs(remaining) / a) - lag)
    target = max(min(axis.limit, brake), axis.creep)
    base = abs(current) if current * direction > 0.0 else 0.0
    return direction * min(target, base + axis.accel * dt)


def angle_to(theta: float, goal: float) -> float:
    """goal's direction as an angle near theta (unwrapped the short way round)."""
    return theta + math.remainder(goal - theta, math.tau)


@dataclass
class Progress:
    """Watches a remaining amount: when did it last shrink by at least `step`."""

    step: float
    best: float = math.inf
    stamp: float | None = None

    def stalled(self, remaining: float, now: float) -> bool:
        """True once remaining has not improved for NO_PROGRESS_TIMEOUT s."""
        if self.stamp is None or remaining < self.best - self.step:
            self.best, self.stamp = remaining, now
            return False
        return now - self.stamp > NO_PROGRESS_TIMEOUT


class Motion:
    """Base of every motion: state, reason, timing, and the step contract."""

    kind = "motion"

    def __init__(self, limits: Limits) -> None:
        self.limits = limits
        self.state = MotionState.RUNNING
        self.reason: str | None = None
        self.started: float | None = None
        self.ended: float | None = None
        self._last: float | None = None

    @property
    def last_step(self) -> float | None:
        """When the motion was last stepped."""
        return self._last

    @property
    def running(self) -> bool:
        """True until done, cancelled or failed."""
        return self.state is MotionState.RUNNING

    def step(self, pose: Pose, now: float) -> Twist:
        """The velocity to command now at pose; ZERO once ended."""
        if not self.running:
            return ZERO
        if self.started is None:
            self.started = now
            self._begin(pose, now)
        dt = 0.0 if self._last is None else max(0.0, now - self._last)
        self._last = now
        twist = self._track(pose, now, dt)
        return twist if self.running else ZERO

    def end(self, state: MotionState, reason: str | None, now: float | None = None) -> None:
        """End the motion as state (done, cancelled, failed) with reason; idempotent."""
        if self.running and state is not MotionState.RUNNING:
            self.state, self.reason = state, reason
            self.ended = now if now is not None else self._last

    def ideal_time(self) -> float:
        """Rest-to-rest duration of the plan under the limits (for the bench's ratio)."""
        raise NotImplementedError

    def report(self) -> dict[str, Any]:
        """progress (0..1), remaining distance (m) and angle (rad), for the API."""
        raise NotImplementedError

    def _begin(self, pose: Pose, now: float) -> None:
        raise NotImplementedError

    def _track(self, pose: Pose, now: float, dt: float) -> Twist:
        raise NotImplementedError


def linear_axis(limits: Limits) -> Axis:
    """Translation: zero within 2 mm, arrived at rest within 5 mm, 2 cm/s creep."""
    return Axis(limits.linear, limits.linear_accel, tolerance=0.002, accept=0.005, creep=0.02,
                latency=LATENCY)


def angular_axis(limits: Limits) -> Axis:
    """Rotation: zero within 3 mrad, arrived at rest within 8 mrad (0.46°), 0.05 rad/s creep."""
    return Axis(limits.angular, limits.angular_accel, tolerance=0.003, accept=0.008,
                creep=0.05, latency=ANGULAR_LATENCY)


@dataclass
class Settle:
    """Within tolerance: command zero until the robot is at rest (or SETTLE_TIMEOUT)."""

    REST_LINEAR = 0.01
    """m/s below which the robot counts as still."""
    REST_ANGULAR = 0.03
    """rad/s below which the robot counts as still."""
    REST_FOR = 0.04
    """s the robot must stay still."""

    since: float | None = None
    still_since: float | None = None
    previous: tuple[float, Pose] | None = None

    @property
    def active(self) -> bool:
        """True while settling (zero is being commanded)."""
        return self.since is not None

    def at_rest(self, pose: Pose, now: float) -> bool:
        """True once the robot has been still for REST_FOR s, or after SETTLE_TIMEOUT."""
        if self.since is None:
            self.since = now
        if self.previous is not None and now > self.previous[0]:
            stamp, last = self.previous
            dt = now - stamp
            still = (math.hypot(pose.x - last.x, pose.y - last.y) / dt < self.REST_LINEAR
                     and abs(pose.theta - last.theta) / dt < self.REST_ANGULAR)
            if not still:
                self.still_since = None
            elif self.still_since is None:
                self.still_since = stamp
        self.previous = (now, pose)
        rested = self.still_since is not None and now - self.still_since >= self.REST_FOR
        return rested or now - self.since >= SETTLE_TIMEOUT

    def reset(self) -> None:
        """Start over (a new phase, or the robot came to rest short of the goal)."""
        self.since = self.still_since = self.previous = None


class LineTracker:
    """Drive along a line from origin in direction heading, `length` m (negative: reverse)."""

    HEADING_GAIN = 3.0
    """rad/s per rad of heading error."""
    LATERAL_GAIN = 4.0
    """rad/s per m of lateral error (steering back onto the line)."""
    INTEGRAL_GAIN = 2.0
    """1/s on the steering error's integral: a robot pulling to one side still ends on the line."""
    INTEGRAL_BOUND = 0.3
    """rad/s: the most the integral may steer."""

    def __init__(self, origin: Pose, heading: float, length: float, limits: Limits) -> None:
        self.origin, self.heading, self.length = origin, heading, length
        self.axis = linear_axis(limits)
        self.max_angular = limits.angular
        self.linear = 0.0
        self._integral = 0.0

    def stop(self) -> None:
        """Forget the speed last commanded (zero went out instead)."""
        self.linear = 0.0

    def remaining(self, pose: Pose) -> float:
        """Signed distance still to go along the line."""
        along = ((pose.x - self.origin.x) * math.cos(self.heading)
                 + (pose.y - self.origin.y) * math.sin(self.heading))
        return self.length - along

    def twist(self, pose: Pose, dt: float) -> Twist:
        """Speed from the trapezoid; steering toward the line's heading and onto the line."""
        remaining = self.remaining(pose)
        self.linear = approach_speed(remaining, self.linear, dt, self.axis)
        if self.linear == 0.0:
            return ZERO
        lateral = (-(pose.x - self.origin.x) * math.sin(self.heading)
                   + (pose.y - self.origin.y) * math.cos(self.heading))
        direction = math.copysign(1.0, self.linear)
        steer = (self.HEADING_GAIN * (pose.theta - self.heading)
                 + self.LATERAL_GAIN * lateral * direction)
        bound = self.INTEGRAL_BOUND / self.INTEGRAL_GAIN
        self._integral = max(-bound, min(bound, self._integral + steer * dt))
        angular = -steer - self.INTEGRAL_GAIN * self._integral
        limit = self.max_angular * min(1.0, abs(self.linear) / 0.1)
        return Twist(self.linear, max(-limit, min(limit, angular)))


class Rotation:
    """Turn in place to an unwrapped heading goal."""

    def __init__(self, goal: float, limits: Limits) -> None:
        self.goal = goal
        self.axis = angular_axis(limits)
        self.angular = 0.0

    def stop(self) -> None:
        """Forget the speed last commanded (zero went out instead)."""
        self.angular = 0.0

    def remaining(self, pose: Pose) -> float:
        """Signed angle still to turn."""
        return self.goal - pose.theta

    def twist(self, pose: Pose, dt: float) -> Twist:
        """Angular speed from the trapezoid, no translation."""
        self.angular = approach_speed(self.goal - pose.theta, self.angular, dt, self.axis)
        return Twist(0.0, self.angular)


class Tracker(Protocol):
    """What a phase drives with: the signed amount left and the velocity toward it."""

    axis: Axis

    def remaining(self, pose: Pose) -> float: ...
    def twist(self, pose: Pose, dt: float) -> Twist: ...
    def stop(self) -> None: ...


class Phase:
    """One leg of a motion: a tracker, the signed amount left, and when it counts as reached."""

    def __init__(self, tracker: Tracker, tolerance: float, settle: bool,
                 progress_step: float, accept: float | None = None) -> None:
        self.tracker = tracker
        self.tolerance = tolerance
        self.accept = tolerance if accept is None else accept
        """Where the robot came to rest counts as arrived within this (≥ tolerance)."""
        self.settle = settle
        self.progress = Progress(progress_step)

    def remaining(self, pose: Pose) -> float:
        """Signed amount still to go (m or rad)."""
        return float(self.tracker.remaining(pose))


PhaseFactory = Callable[[Pose], Phase | None]
"""Builds a phase from the pose it starts at (None: nothing to do, skip it)."""


class PhasedMotion(Motion):
    """A motion made of phases run in order; the last one settles before the motion is done."""

    def __init__(self, limits: Limits) -> None:
        super().__init__(limits)
        self._factories: list[PhaseFactory] = []
        self.phase: Phase | None = None
        self._settle = Settle()
        self.pose: Pose | None = None

    def _begin(self, pose: Pose, now: float) -> None:
        self._factories = self._plan(pose)
        self._next_phase(pose, now)

    def _plan(self, pose: Pose) -> list[PhaseFactory]:
        raise NotImplementedError

    def _next_phase(self, pose: Pose, now: float) -> None:
        self.phase = None
        self._settle.reset()
        while self._factories and self.phase is None:
            self.phase = self._factories.pop(0)(pose)
        if self.phase is None:
            self.end(MotionState.DONE, "arrived", now)

    def _track(self, pose: Pose, now: float, dt: float) -> Twist:
        self.pose = pose
        phase = self.phase
        if phase is None:
            return ZERO
        remaining = phase.remaining(pose)
        last = not self._factories
        if abs(remaining) <= phase.tolerance and not (phase.settle or last):
            self._next_phase(pose, now)
            return self._track(pose, now, 0.0) if self.running else ZERO
        if abs(remaining) <= phase.tolerance or self._settle.active:
            # zero until at rest, then judge where it stopped (no chasing a rolling robot)
            phase.tracker.stop()
            if not self._settle.at_rest(pose, now):
                return ZERO
            if abs(remaining) <= phase.accept:
                self._next_phase(pose, now)
                return self._track(pose, now, 0.0) if self.running else ZERO
            self._settle.reset()
            # it came to rest off the goal: the robot lags more than assumed, approach gentler
            axis = phase.tracker.axis
            phase.tracker.axis = replace(axis, latency=min(MAX_LATENCY, 2.0 * axis.latency))
        if phase.progress.stalled(abs(remaining), now):
            self.end(MotionState.FAILED, f"no progress for {NO_PROGRESS_TIMEOUT:g} s", now)
            return ZERO
        twist: Twist = phase.tracker.twist(pose, dt)
        return twist
