"""The firmware's control loop pieces: float32 CIR odometry and the PID with its integral quirk."""

from __future__ import annotations

import math

import numpy as np

from protocol import PidConstants

from .physics import PWM_PERIOD

F32 = np.float32
STRAIGHT_THRESHOLD = F32(0.005)
"""|θ_step| below this (rad) is taken as a straight translation."""


def to_pwm(value: float) -> int:
    """Cast to int the way the Cortex-M7 does (NaN → 0, saturating), then clamp to ±3840."""
    if value != value:  # NaN
        return 0
    if value >= PWM_PERIOD:
        return PWM_PERIOD
    if value <= -PWM_PERIOD:
        return -PWM_PERIOD
    return int(value)


class Pid:
    """`fmw_pid`: output = P·e + I·sum + D·(e − e_prev); the anti-windup undoes the sum at once."""

    def __init__(self, gains: PidConstants) -> None:
        self.gains = gains
        self.integral = 0.0
        self.previous_error = 0.0

    def reset(self) -> None:
        """Forget the previous error and the sum."""
        self.integral = 0.0
        self.previous_error = 0.0

    def update(self, error: float) -> int:
        """One step; returns the clamped integer output.

        In float64 rather than the board's float32: the int cast and the clamp hide the
        difference, and the loop runs 1465 times a second.
        """
        g = self.gains
        e = float(error)
        integral = self.integral + e
        output = (
            g.proportional * e + g.integral * integral + g.derivative * (e - self.previous_error)
        )
        self.integral = integral - e  # the firmware's "anti-windup": the sum never grows
        self.previous_error = e
        return to_pwm(output)


class Odometry:
    """The pose as a 3×3 float32 homogeneous matrix, post-multiplied by each tick's step.

    The pose fields the status reports are all zero until the first tick (firmware.md,
    item 8) unless `identity_at_power_up` (the fixed firmware).
    """

    def __init__(self, identity_at_power_up: bool = False) -> None:
        self.matrix = np.eye(3, dtype=F32)
        self.updated = identity_at_power_up

    def update(self, d_left: np.float32, d_right: np.float32, baseline: np.float32) -> None:
        """Rotate about the instantaneous centre of rotation (or translate when nearly straight)."""
        self.updated = True
        m = self.matrix
        theta = F32((d_right - d_left) / baseline)
        if abs(theta) < STRAIGHT_THRESHOLD:
            d = F32((d_left + d_right) / F32(2.0))
            # matrix @ [[1, 0, d], [0, 1, 0], [0, 0, 1]]: only the last column changes
            m[0, 2] = m[0, 0] * d + m[0, 2]
            m[1, 2] = m[1, 0] * d + m[1, 2]
            return
        radius = F32(d_right / theta - baseline / F32(2.0))
        c, s = np.cos(theta), np.sin(theta)
        step = np.array(
            [[c, -s, radius * s], [s, c, radius * (F32(1.0) - c)], [0, 0, 1]], dtype=F32
        )
        self.matrix = m @ step

    @property
    def x(self) -> float:
        """Position x (m)."""
        return float(self.matrix[0, 2])

    @property
    def y(self) -> float:
        """Position y (m)."""
        return float(self.matrix[1, 2])

    @property
    def orientation(self) -> tuple[float, float]:
        """Elements [0][0] and [0][1]: (cos θ, −sin θ); (0, 0) before the first tick."""
        if not self.updated:
            return 0.0, 0.0
        return float(self.matrix[0, 0]), float(self.matrix[0, 1])

    @property
    def theta(self) -> float:
        """Heading (rad, CCW positive)."""
        return math.atan2(float(self.matrix[1, 0]), float(self.matrix[0, 0]))
