"""A unicycle for the motion tests: commands through the real arbiter, a lagging plant.

Written here, not taken from the emulator: the motions must close their loop on whatever
pose they are fed, so the tests feed them this plant's (ideal or lagging) pose.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from p3dx_web.control.arbiter import CommandArbiter, SourceSpec
from p3dx_web.core.types import Pose, Twist
from p3dx_web.motion.base import Limits, Motion, MotionState

LIMITS = Limits(linear=0.75, angular=2.0, linear_accel=1.0, angular_accel=3.0)


@dataclass
class Plant:
    """Unicycle whose wheel speeds follow the command with a first-order lag, a gain and delay."""

    lag: float = 0.05
    gain: float = 0.94
    delay_steps: int = 1
    angular_bias: float = 0.0
    """rad/s added to the turn rate while moving (one wheel a little slower)."""
    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0
    linear: float = 0.0
    angular: float = 0.0

    def __post_init__(self) -> None:
        self._pipeline: deque[Twist] = deque([Twist()] * self.delay_steps)

    def advance(self, command: Twist, dt: float, substeps: int = 10) -> None:
        """Integrate dt under command (applied after the delay)."""
        self._pipeline.append(command)
        applied = self._pipeline.popleft()
        h = dt / substeps
        decay = math.exp(-h / self.lag) if self.lag > 0 else 0.0
        for _ in range(substeps):
            self.linear = (self.gain * applied.linear
                           + (self.linear - self.gain * applied.linear) * decay)
            self.angular = (self.gain * applied.angular
                            + (self.angular - self.gain * applied.angular) * decay)
            mid = self.theta + self.angular * h / 2.0
            self.x += self.linear * h * math.cos(mid)
            self.y += self.linear * h * math.sin(mid)
            self.theta += (self.angular + self.angular_bias * (abs(self.linear) > 1e-3)) * h

    @property
    def pose(self) -> Pose:
        """The pose, heading unwrapped."""
        return Pose(self.x, self.y, self.theta)


@dataclass
class Run:
    """What a simulated motion did: its end, duration, trace and the plant at the end."""

    motion: Motion
    plant: Plant
    duration: float
    trace: list[Pose]
    commands: list[Twist]


def simulate(motion: Motion, plant: Plant | None = None, *, period: float = 0.02,
             limit: float = 60.0, after: float = 0.5, limits: Limits = LIMITS) -> Run:
    """Step motion at the poll period through a CommandArbiter into plant until it ends."""
    plant = plant or Plant()
    arbiter = CommandArbiter({"motion": SourceSpec(7, 0.5)}, max_linear=limits.linear,
                             max_angular=limits.angular, max_linear_accel=limits.linear_accel,
                             max_angular_accel=limits.angular_accel)
    now, trace, commands = 0.0, [plant.pose], []
    while motion.running and now < limit:
        twist = motion.step(plant.pose, now)
        arbiter.command("motion", twist.linear, twist.angular, now)
        out = arbiter.step(now) or Twist()
        commands.append(out)
        plant.advance(out, period)
        now += period
        trace.append(plant.pose)
    duration = now
    for _ in range(round(after / period)):  # the robot after zero: where it comes to rest
        plant.advance(Twist(), period)
        trace.append(plant.pose)
    assert motion.state is not MotionState.RUNNING, "motion still running at the time limit"
    return Run(motion, plant, duration, trace, commands)
