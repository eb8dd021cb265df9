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
    if math.isnan(value):
        return 0
    if math.isinf(value):
        return PWM_PERIOD if value > 0 else -PWM_PERIOD
    return max(-PWM_PERIOD, min(PWM_PERIOD, int(value)))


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
        """One step in float32, as on the board; returns the clamped integer output."""
        g = self.gains
        e = F32(error)
        integral = F32(self.integral) + e
        with np.errstate(all="ignore"):  # inf or NaN gains overflow exactly as the FPU does
            output = (
                F32(g.proportional) * e
                + F32(g.integral) * integral
                + F32(g.derivative) * (e - F32(self.previous_error))
            )
        self.integral = float(integral - e)  # the firmware's "anti-windup": the sum never grows
        self.previous_error = float(e)
        return to_pwm(float(output))


class Odometry:
    """The pose as a 3×3 float32 homogeneous matrix, post-multiplied by each tick's step."""

    def __init__(self) -> None:
        self.matrix = np.eye(3, dtype=F32)

    def update(self, d_left: np.float32, d_right: np.float32, baseline: np.float32) -> None:
        """Rotate about the instantaneous centre of rotation (or translate when nearly straight)."""
        theta = F32((d_right - d_left) / baseline)
        if abs(theta) < STRAIGHT_THRESHOLD:
            d = F32((d_left + d_right) / F32(2.0))
            step = np.array([[1, 0, d], [0, 1, 0], [0, 0, 1]], dtype=F32)
        else:
            radius = F32(d_right / theta - baseline / F32(2.0))
            c, s = np.cos(theta), np.sin(theta)
            step = np.array(
                [[c, -s, radius * s], [s, c, radius * (F32(1.0) - c)], [0, 0, 1]], dtype=F32
            )
        self.matrix = self.matrix @ step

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
        """Elements [0][0] and [0][1]: (cos θ, −sin θ)."""
        return float(self.matrix[0, 0]), float(self.matrix[0, 1])

    @property
    def theta(self) -> float:
        """Heading (rad, CCW positive)."""
        return math.atan2(float(self.matrix[1, 0]), float(self.matrix[0, 0]))
