"""The robot itself, not the firmware: motors, wheels, body and battery as pure step functions."""

from __future__ import annotations

import math
import random
from typing import NamedTuple

from .config import EmulatorConfig

PWM_PERIOD = 3840
"""Full duty in PWM counts (the firmware's timer period)."""


class Pose(NamedTuple):
    """A planar pose: metres and radians (CCW positive), odom frame (a tuple: cheap per tick)."""

    x: float
    y: float
    theta: float


def drive_step(drive: float, duty: int, config: EmulatorConfig, dt: float) -> float:
    """The winding current (as an effective duty) following the PWM duty with its L/R lag."""
    tau = config.motor_electrical_time_constant
    if tau <= 0.0:
        return float(duty)
    return duty + (drive - duty) * math.exp(-dt / tau)


def wheel_step(speed: float, duty: float, supply_ratio: float, config: EmulatorConfig,
               dt: float) -> tuple[float, float]:
    """First-order motor with a torque (acceleration) limit: (speed after dt, distance rolled)."""
    target = config.top_speed * supply_ratio * duty / PWM_PERIOD
    tau = config.motor_time_constant
    decay = math.exp(-dt / tau)
    new_speed = target + (speed - target) * decay
    limit = config.max_acceleration * dt
    if abs(new_speed - speed) <= limit:
        return new_speed, target * dt + (speed - target) * tau * (1.0 - decay)
    new_speed = speed + math.copysign(limit, new_speed - speed)
    return new_speed, (speed + new_speed) / 2.0 * dt


def body_step(pose: Pose, d_left: float, d_right: float, baseline: float) -> Pose:
    """Move a differential-drive body by its wheels' ground distances (exact arc)."""
    d_theta = (d_right - d_left) / baseline
    d_centre = (d_left + d_right) / 2.0
    if abs(d_theta) < 1e-12:
        dx, dy = d_centre, 0.0
    else:
        radius = d_centre / d_theta
        dx, dy = radius * math.sin(d_theta), radius * (1.0 - math.cos(d_theta))
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    theta = math.remainder(pose.theta + d_theta, math.tau)
    return Pose(pose.x + c * dx - s * dy, pose.y + s * dx + c * dy, theta)


def battery_step(charge: float, load: float, config: EmulatorConfig, dt: float) -> float:
    """State of charge (1 full, 0 empty) after dt at load = mean |duty| / full duty."""
    drain = dt * (load / config.battery_runtime_s + 1.0 / config.battery_idle_runtime_s)
    return max(0.0, charge - drain)


def battery_volts(charge: float, load: float, config: EmulatorConfig) -> float:
    """Terminal voltage: open-circuit voltage by charge, less the sag under load."""
    span = config.battery_full_v - config.battery_empty_v
    open_circuit = config.battery_empty_v + span * charge
    return open_circuit - config.battery_load_sag_v * load


class RobotBody:
    """The physical robot's state, stepped by `step(dt)` under the duty the motors hold."""

    def __init__(self, config: EmulatorConfig) -> None:
        self.config = config
        self.pose = Pose(0.0, 0.0, 0.0)
        self.wheel_speed = [0.0, 0.0]
        """Wheel surface speed (m/s), left and right."""
        self.encoder_position = [0.0, 0.0]
        """True wheel rotation in encoder lines (quadrature cycles, float)."""
        self.duty = [0, 0]
        """Signed PWM the motor driver applies right now (0 when stopped or disabled)."""
        self.drive = [0.0, 0.0]
        """The duty the winding current follows (lagging `duty` by the electrical time constant)."""
        self.charge = 1.0
        self._rng = random.Random(config.seed)

    @property
    def load(self) -> float:
        """Mean |duty| of the two motors as a fraction of full duty."""
        return (abs(self.duty[0]) + abs(self.duty[1])) / (2.0 * PWM_PERIOD)

    @property
    def volts(self) -> float:
        """Battery terminal voltage now."""
        return battery_volts(self.charge, self.load, self.config)

    def set_volts(self, volts: float) -> None:
        """Set the charge so that the open-circuit voltage is volts (tests, demos)."""
        cfg = self.config
        if not math.isfinite(volts):
            raise ValueError(f"battery voltage must be finite, got {volts!r}")
        span = cfg.battery_full_v - cfg.battery_empty_v
        self.charge = min(1.0, max(0.0, (volts - cfg.battery_empty_v) / span))

    def step(self, dt: float) -> None:
        """Advance the robot by dt seconds with the current duty held."""
        if dt <= 0.0:
            return
        cfg = self.config
        ratio = max(0.0, self.volts / cfg.battery_full_v)
        circumferences = (cfg.true_wheel_circumference_left, cfg.true_wheel_circumference_right)
        ground = [0.0, 0.0]
        for i in (0, 1):
            self.drive[i] = drive_step(self.drive[i], self.duty[i], cfg, dt)
            speed, rolled = wheel_step(self.wheel_speed[i], self.drive[i], ratio, cfg, dt)
            self.wheel_speed[i] = speed
            self.encoder_position[i] += (
                rolled / circumferences[i] * cfg.encoder_lines_per_revolution
            )
            slip = 1.0 + cfg.slip_noise * self._rng.gauss(0.0, 1.0) if cfg.slip_noise else 1.0
            ground[i] = rolled * slip
        self.pose = body_step(self.pose, ground[0], ground[1], cfg.true_baseline)
        self.charge = battery_step(self.charge, self.load, cfg, dt)

    def encoder_count(self, wheel: int, edges_per_line: int = 4) -> int:
        """Edges a quadrature decoder counting edges_per_line (2 or 4) has seen since power-up."""
        return math.floor(self.encoder_position[wheel] * edges_per_line)
