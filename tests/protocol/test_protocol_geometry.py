"""Geometry helpers: the firmware's (cos θ, −sin θ) orientation and its wheel setpoint formula."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from protocol import (
    body_velocity,
    heading_from_orientation,
    orientation_from_heading,
    wheel_setpoints,
    yaw_quaternion,
)

ANGLE = st.floats(-math.pi + 1e-9, math.pi, allow_nan=False)
SPEED = st.floats(-5, 5, allow_nan=False)
BASELINE = st.floats(0.05, 2.0, allow_nan=False)


@pytest.mark.parametrize(
    ("orientation_x", "orientation_y", "theta"),
    [(1.0, 0.0, 0.0), (0.0, -1.0, math.pi / 2), (0.0, 1.0, -math.pi / 2), (-1.0, 0.0, math.pi)],
    ids=["ahead", "left_turn", "right_turn", "reversed"],
)
def test_heading_from_the_firmware_orientation(
    orientation_x: float, orientation_y: float, theta: float
) -> None:
    """θ = atan2(−orientation_y, orientation_x): a left turn (CCW) has orientation_y < 0."""
    got = heading_from_orientation(orientation_x, orientation_y)
    assert -math.pi <= got <= math.pi
    assert math.remainder(got - theta, math.tau) == pytest.approx(0.0, abs=1e-12)


@given(ANGLE)
@settings(deadline=None)
def test_orientation_and_heading_are_inverse(theta: float) -> None:
    """orientation_from_heading undoes heading_from_orientation."""
    assert heading_from_orientation(*orientation_from_heading(theta)) == pytest.approx(theta)


def test_wheel_setpoints_follow_the_firmware_formula() -> None:
    """left = v − b·ω/2, right = v + b·ω/2 (firmware.md)."""
    assert wheel_setpoints(0.5, 1.0, 0.4) == pytest.approx((0.3, 0.7))
    assert wheel_setpoints(0.0, 0.0, 0.4) == (0.0, 0.0)


@given(SPEED, SPEED, BASELINE)
@settings(deadline=None)
def test_body_velocity_inverts_wheel_setpoints(linear: float, angular: float, base: float) -> None:
    """Wheel speeds made from a body velocity give that velocity back."""
    v_left, v_right = wheel_setpoints(linear, angular, base)
    back = body_velocity(v_left, v_right, base)
    assert back == pytest.approx((linear, angular), abs=1e-9)


@given(ANGLE)
@settings(deadline=None)
def test_yaw_quaternion_is_a_unit_rotation_about_z(theta: float) -> None:
    """(0, 0, sin θ/2, cos θ/2): unit length, and its yaw is θ."""
    x, y, z, w = yaw_quaternion(theta)
    assert (x, y) == (0.0, 0.0)
    assert math.hypot(z, w) == pytest.approx(1.0)
    assert math.atan2(2 * w * z, 1 - 2 * z * z) == pytest.approx(theta)
