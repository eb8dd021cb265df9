"""`EmulatorConfig`: one object initialises the whole board, like `fmw_init(&FMW_InitInfo)`."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, Literal

TIMER_CLOCK_HZ = 96_000_000
"""The timers' clock (APB1 × 2): TIM6 and TIM7 count it."""
CONTROL_HZ = TIMER_CLOCK_HZ / 65536
"""TIM6, prescaler 0, period 65535: 1464.84 Hz (the firmware's comment says 100 Hz)."""
WATCHDOG_CHECK_HZ = TIMER_CLOCK_HZ / 10800 / 10000
"""TIM7, prescaler 10799, period 9999: 0.889 Hz (the comment says 1 Hz)."""
FIRMWARES = ("stock", "fixed")


@dataclass
class EmulatorConfig:
    """The physical robot and the board's fixed timing; the firmware's own defaults are separate.

    `firmware="stock"` is upstream 1d7d1ae as it runs, bugs included (firmware.md, "What the
    code really does"); `"fixed"` is the same board with those bugs fixed (see `Firmware`).
    """

    firmware: Literal["stock", "fixed"] = "stock"
    control_hz: float = CONTROL_HZ
    """Control-loop rate; other rates (e.g. 100) only for tests that are about something else."""
    baud: int | None = 115200
    """The board's UART: an answer occupies the line 41 × 10 / baud s, with reception off
    meanwhile (None: answers take no time). A transport sets it to its own pacing."""
    watchdog_ms: int = 2000
    true_baseline: float = 0.33
    true_wheel_circumference_left: float = 0.195 * math.pi
    true_wheel_circumference_right: float = 0.195 * math.pi
    encoder_lines_per_revolution: int = 19150
    """Quadrature cycles per wheel revolution (500-line encoder × 38.3:1 gearbox); the stock
    firmware's timers count them ×2 on the left and ×4 on the right."""
    motor_time_constant: float = 0.1
    """Seconds for a wheel to cover 63 % of a step in commanded speed."""
    motor_electrical_time_constant: float = 0.002
    """Seconds for the winding current to follow the PWM (L/R): a duty that changes every
    control tick drives the wheel by its mean (0 = no lag)."""
    top_speed: float = 1.2
    """Wheel speed in m/s at full duty (3840) on a full battery."""
    max_acceleration: float = 2.0
    """Wheel acceleration limit (m/s²): motor torque against the robot's 9 kg."""
    slip_noise: float = 0.0
    """Standard deviation of the ground-speed / wheel-speed ratio per control tick (0 = no slip)."""
    seed: int | None = None
    battery_full_v: float = 12.9
    battery_empty_v: float = 11.0
    battery_runtime_s: float = 3 * 3600.0
    """Seconds from full to empty with both motors at full duty."""
    battery_idle_runtime_s: float = 24 * 3600.0
    """Seconds from full to empty with the motors idle (electronics only)."""
    battery_load_sag_v: float = 0.4
    """Voltage lost to internal resistance with both motors at full duty."""
    watchdog_check_hz: float = WATCHDOG_CHECK_HZ

    def __post_init__(self) -> None:
        """Refuse values no board could have, before anything runs."""
        positive = (
            "control_hz",
            "true_baseline",
            "true_wheel_circumference_left",
            "true_wheel_circumference_right",
            "encoder_lines_per_revolution",
            "motor_time_constant",
            "max_acceleration",
            "top_speed",
            "battery_runtime_s",
            "battery_idle_runtime_s",
            "watchdog_check_hz",
        )
        for name in positive:
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"EmulatorConfig.{name} must be a positive number, got {value!r}")
        if self.firmware not in FIRMWARES:
            raise ValueError(
                f"EmulatorConfig.firmware must be one of {FIRMWARES}, got {self.firmware!r}"
            )
        if self.baud is not None and not (isinstance(self.baud, int) and self.baud > 0):
            raise ValueError(
                f"EmulatorConfig.baud must be a positive int or None, got {self.baud!r}"
            )
        if not (isinstance(self.watchdog_ms, int) and self.watchdog_ms > 0):
            raise ValueError(
                f"EmulatorConfig.watchdog_ms must be a positive int, got {self.watchdog_ms!r}"
            )
        if not (math.isfinite(self.slip_noise) and 0.0 <= self.slip_noise < 1.0):
            raise ValueError(
                f"EmulatorConfig.slip_noise must be in [0, 1), got {self.slip_noise!r}"
            )
        if not self.battery_empty_v < self.battery_full_v:
            raise ValueError("EmulatorConfig.battery_empty_v must be below battery_full_v")
        if not (math.isfinite(self.motor_electrical_time_constant)
                and self.motor_electrical_time_constant >= 0.0):
            raise ValueError("EmulatorConfig.motor_electrical_time_constant must be >= 0")
        if not self.battery_load_sag_v >= 0.0:
            raise ValueError("EmulatorConfig.battery_load_sag_v must be >= 0")

    @classmethod
    def from_mapping(
        cls, values: dict[str, Any], base: EmulatorConfig | None = None
    ) -> EmulatorConfig:
        """A config from field names (e.g. a TOML table); unknown names are a ValueError."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f"unknown EmulatorConfig fields: {', '.join(unknown)}")
        merged = {f.name: getattr(base or cls(), f.name) for f in fields(cls)}
        merged.update(values)
        return cls(**merged)
