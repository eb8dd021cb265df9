"""Conversions a host needs between the firmware's numbers and the robot's motion."""

from __future__ import annotations

import math


def heading_from_orientation(orientation_x: float, orientation_y: float) -> float:
    """θ in radians, CCW positive, from the firmware's (cos θ, −sin θ) pair."""
    return math.atan2(-orientation_y, orientation_x)


def orientation_from_heading(theta: float) -> tuple[float, float]:
    """The firmware's (orientation_x, orientation_y) = (cos θ, −sin θ) for heading θ."""
    return math.cos(theta), -math.sin(theta)


def wheel_setpoints(linear: float, angular: float, baseline: float) -> tuple[float, float]:
    """Left and right wheel speeds (m/s) for a body velocity, as the firmware computes them."""
    half = baseline * angular / 2.0
    return linear - half, linear + half


def body_velocity(v_left: float, v_right: float, baseline: float) -> tuple[float, float]:
    """Linear (m/s) and angular (rad/s, CCW positive) velocity from wheel speeds."""
    return (v_left + v_right) / 2.0, (v_right - v_left) / baseline


def yaw_quaternion(theta: float) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of a rotation by theta about z."""
    return 0.0, 0.0, math.sin(theta / 2.0), math.cos(theta / 2.0)
