"""What one calibration drive is: its legs as motions, its start pose, and where it ended.

A run records the host pose (and in demo the true pose) at its start; its end is expressed
in that start frame (REP-103: x forward at the start, y left), so the operator measures with
a tape from a mark on the floor, and the error is measured − odometry in that same frame.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

from p3dx_web.core.types import Pose
from p3dx_web.motion.base import Limits, Motion
from p3dx_web.motion.moves import Drive, GoTo

TruthSource = Callable[[], Pose | None]
"""The demo's ground truth (the emulator's world frame), or None when there is none."""


class RunState(StrEnum):
    """Where one run is."""

    PENDING = "pending"
    DRIVING = "driving"
    AWAITING = "awaiting_measurement"
    MEASURED = "measured"
    FAILED = "failed"


def relative(start: Pose, end: Pose) -> tuple[float, float]:
    """end's position in the frame of start (x forward along start's heading, y left)."""
    dx, dy = end.x - start.x, end.y - start.y
    c, s = math.cos(start.theta), math.sin(start.theta)
    return (c * dx + s * dy, -s * dx + c * dy)


@dataclass
class Run:
    """One drive: a square (direction "cw"/"ccw") or the wheel check's straight ("straight")."""

    index: int
    direction: str
    state: RunState = RunState.PENDING
    reason: str | None = None
    start: Pose | None = None
    true_start: Pose | None = None
    start_ticks: tuple[float, float] = (0.0, 0.0)
    odometry: tuple[float, float] | None = None
    """Where the host odometry says the robot ended, in the start frame."""
    truth: tuple[float, float] | None = None
    """Demo: where the robot really ended (start frame), from the emulator."""
    ticks: tuple[float, float] | None = None
    measured: tuple[float, float] | None = None
    attempts: int = 0
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def error(self) -> tuple[float, float] | None:
        """measured − odometry (start frame), once measured."""
        if self.measured is None or self.odometry is None:
            return None
        return (self.measured[0] - self.odometry[0], self.measured[1] - self.odometry[1])

    def begin(self, pose: Pose, truth: Pose | None, ticks: tuple[float, float]) -> None:
        """Mark the start (a repeated run starts afresh)."""
        self.state, self.reason = RunState.DRIVING, None
        self.start, self.true_start, self.start_ticks = pose, truth, ticks
        self.odometry = self.truth = self.ticks = self.measured = None
        self.attempts += 1

    def finish(self, pose: Pose, truth: Pose | None, ticks: tuple[float, float]) -> None:
        """The drive ended at rest: the odometry's end (and the truth's) in the start frame."""
        assert self.start is not None
        self.odometry = relative(self.start, pose)
        if truth is not None and self.true_start is not None:
            self.truth = relative(self.true_start, truth)
        self.ticks = (ticks[0] - self.start_ticks[0], ticks[1] - self.start_ticks[1])
        self.state = RunState.AWAITING

    def fail(self, reason: str) -> None:
        """The drive did not finish: it can be repeated."""
        self.state, self.reason = RunState.FAILED, reason

    def as_dict(self) -> dict[str, Any]:
        """The API's view."""
        return {"index": self.index, "direction": self.direction, "state": self.state.value,
                "reason": self.reason, "attempts": self.attempts,
                "odometry": _xy(self.odometry), "measured": _xy(self.measured),
                "error": _xy(self.error), "ticks": _lr(self.ticks), **self.extra}


def _xy(point: tuple[float, float] | None) -> dict[str, float] | None:
    return None if point is None else {"x": point[0], "y": point[1]}


def _lr(pair: tuple[float, float] | None) -> dict[str, float] | None:
    return None if pair is None else {"left": pair[0], "right": pair[1]}


def square_legs(start: Pose, side: float, direction: str, limits: Limits) -> list[Motion]:
    """Four go-tos closing a square of `side` on the odometry, turning right (cw) or left
    (ccw) at each corner, ending on the start heading (four corners, as in the paper)."""
    turn = -1.0 if direction == "cw" else 1.0
    corners = [(side, 0.0), (side, turn * side), (0.0, turn * side), (0.0, 0.0)]
    c, s = math.cos(start.theta), math.sin(start.theta)
    legs: list[Motion] = []
    for k, (x, y) in enumerate(corners, start=1):
        heading = start.theta + turn * k * math.pi / 2
        legs.append(GoTo(start.x + c * x - s * y, start.y + s * x + c * y,
                         math.remainder(heading, math.tau), limits))
    return legs


def straight_leg(distance: float, limits: Limits) -> list[Motion]:
    """The wheel check's drive: straight on by the odometry."""
    return [Drive(distance, limits)]
