"""Velocity command arbitration in the twist_mux shape, with limits, ramps and an e-stop latch.

Pure and clock-injected: every method that depends on time takes `now` (seconds, any
monotonic origin), so tests run it in virtual time. Rules:

- each source has a priority and a timeout; the highest-priority *live* source wins;
- commands are clamped to the server's limits before anything else;
- acceleration limits ramp speed-ups; slowing down (or an expiry, a latch, a clear) is
  never delayed, and a reversal drops to zero at once, then ramps;
- when every source has expired the output is zero, sent once, then held (`step` → None).

The e-stop latch is not kept here (it is the safety model's, `safety/model.py`): the
controller clears the arbiter when it latches, and refuses commands while it holds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from p3dx_web.core.types import ZERO, Twist

TELEOP = "teleop"
MOTION = "motion"
"""A motion the server runs itself (`motion_runner`): below teleop, above REST."""
REST = "rest"
FOXGLOVE = "foxglove"
ROS2 = "ros2"
"""Twist from the ROS 2 node (`--ros2`): below teleop (10), above REST (5)."""


@dataclass(frozen=True, slots=True)
class SourceSpec:
    """One command source: higher priority wins while its last command is younger than timeout."""

    priority: int
    timeout: float


@dataclass(slots=True)
class _Held:
    twist: Twist
    stamp: float


def _clamp(value: float, limit: float) -> float:
    return max(-limit, min(limit, value))


def _ramp(current: float, target: float, max_step: float) -> float:
    """Move current toward target; speed-ups limited to max_step, slow-downs immediate."""
    if current * target < 0.0:
        current = 0.0
    if abs(target) <= abs(current):
        return target
    return current + _clamp(target - current, max_step)


class CommandArbiter:
    """Pick the velocity that goes on the wire from several timed, prioritised sources."""

    MAX_RAMP_DT = 0.1
    """s: a gap between steps longer than this ramps as if it were this long."""

    def __init__(
        self,
        sources: dict[str, SourceSpec],
        *,
        max_linear: float,
        max_angular: float,
        max_linear_accel: float,
        max_angular_accel: float,
    ) -> None:
        self._sources = dict(sources)
        self._held: dict[str, _Held] = {}
        self._last_command: dict[str, float] = {}
        self._max = Twist(max_linear, max_angular)
        self._accel = Twist(max_linear_accel, max_angular_accel)
        self._output = ZERO
        self._output_source: str | None = None
        self._last_step: float | None = None
        self._zero_sent = True

    @property
    def output(self) -> Twist:
        """The velocity last returned by `step` (what is on the wire)."""
        return self._output

    @property
    def output_source(self) -> str | None:
        """The source that produced the last output, None when holding zero."""
        return self._output_source

    def command(self, source: str, linear: float, angular: float, now: float) -> Twist:
        """Record a command from source; return it as clamped. ValueError on bad input."""
        if source not in self._sources:
            raise ValueError(f"unknown command source {source!r}")
        if not (math.isfinite(linear) and math.isfinite(angular)):
            raise ValueError("velocity must be finite")
        twist = Twist(_clamp(linear, self._max.linear), _clamp(angular, self._max.angular))
        self._held[source] = _Held(twist, now)
        self._last_command[source] = now
        return twist

    def last_command_at(self, source: str) -> float | None:
        """When source last commanded (kept through release, clear and latch), None if never."""
        return self._last_command.get(source)

    def sources_above(self, source: str) -> list[str]:
        """The sources whose commands outrank source's."""
        priority = self._sources[source].priority
        return [name for name, spec in self._sources.items() if spec.priority > priority]

    def release(self, source: str) -> None:
        """Forget source's command at once (its client vanished or handed over)."""
        self._held.pop(source, None)

    def clear(self) -> None:
        """Forget every command (link lost, mode changed): nothing resumes by itself."""
        self._held.clear()
        self._output = ZERO
        self._output_source = None

    def active_source(self, now: float) -> str | None:
        """The highest-priority source whose command is still live, None if all expired."""
        best: str | None = None
        for name, held in self._held.items():
            spec = self._sources[name]
            if now - held.stamp > spec.timeout:
                continue
            if best is None or spec.priority > self._sources[best].priority:
                best = name
        return best

    def step(self, now: float) -> Twist | None:
        """The velocity to send now, or None when zero has been sent and is being held."""
        gap = self.MAX_RAMP_DT if self._last_step is None else max(0.0, now - self._last_step)
        dt = min(gap, self.MAX_RAMP_DT)
        self._last_step = now
        source = self.active_source(now)
        if source is None:
            self._output_source = None
            self._output = ZERO
            if self._zero_sent:
                return None
            self._zero_sent = True
            return ZERO
        target = self._held[source].twist
        self._output = Twist(
            _ramp(self._output.linear, target.linear, self._accel.linear * dt),
            _ramp(self._output.angular, target.angular, self._accel.angular * dt),
        )
        self._output_source = source
        self._zero_sent = self._output == ZERO
        return self._output

    def mark_zero_pending(self) -> None:
        """Make the next idle `step` send zero once more (after a reconnect or a resume)."""
        self._zero_sent = False


class DriverSeat:
    """One driver per teleop source: the first client drives, later ones watch until take-over."""

    def __init__(self) -> None:
        self.driver: str | None = None

    def join(self, client: str) -> bool:
        """A client connected; True if it drives now (nobody else was)."""
        if self.driver is None:
            self.driver = client
        return self.driver == client

    def leave(self, client: str) -> bool:
        """A client went away; True if it was the driver (the seat is now empty)."""
        if self.driver == client:
            self.driver = None
            return True
        return False

    def take_over(self, client: str) -> str | None:
        """client becomes the driver; return the previous driver if it was someone else."""
        previous = self.driver
        self.driver = client
        return previous if previous != client else None
