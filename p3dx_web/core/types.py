"""Small value types every layer shares: a body velocity and a planar pose."""

from __future__ import annotations

from dataclasses import dataclass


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
