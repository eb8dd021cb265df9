"""Small value types every layer shares: a body velocity, a planar pose, the board's mode."""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum


@dataclass(frozen=True, slots=True)
class Twist:
    """A body velocity: linear m/s (x forward), angular rad/s (CCW positive)."""

    linear: float = 0.0
    angular: float = 0.0


ZERO = Twist()


@dataclass(frozen=True, slots=True)
class Pose:
    """A planar pose in the odom frame: metres, radians (continuous, not wrapped)."""

    x: float
    y: float
    theta: float


class RobotMode(StrEnum):
    """The firmware's mode as the server knows it (the firmware never reports it)."""

    CONFIG = "config"
    RUN = "run"
    EMERGENCY = "emergency"
    UNKNOWN = "unknown"
