"""What the firmware keeps between messages: its mode, configuration, setpoints, accumulators."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

from protocol import DEFAULT_GAINS, DEFAULT_LED, DEFAULT_ROBOT, ConfigLed, ConfigRobot


class Mode(IntEnum):
    """The firmware's modes; Config at power-up."""

    CONFIG = 1
    RUN = 2
    EMERGENCY = 3


__all__ = ["DEFAULT_GAINS", "FirmwareState", "Mode", "StatusAccumulator"]


@dataclass
class StatusAccumulator:
    """What a status Response reports since the previous one: ticks and milliseconds.

    `last_ms` is the firmware's `static float time_millis_previous`: 0 at power-up, never
    reset by a mode change, so the first status counts from reset (item 6).
    """

    ticks_left: int = 0
    ticks_right: int = 0
    last_ms: float = 0.0


@dataclass
class FirmwareState:
    """Everything the firmware keeps between messages (all of it survives mode changes)."""

    mode: Mode = Mode.CONFIG
    previous_mode: Mode | None = None
    """`mode_previous`: set by every transition, cleared (FMW_Mode_None) by emergency-end."""
    robot: ConfigRobot = DEFAULT_ROBOT
    led: ConfigLed = DEFAULT_LED
    setpoints: tuple[float, float] = (0.0, 0.0)
    cross_setpoint: float = 0.0
    speeds: tuple[float, float] = (0.0, 0.0)
    """Wheel speeds (left, right) the last control tick measured, m/s."""
    angular_speed: float = 0.0
    control_running: bool = False
    motors_were_running: bool = False
    status: StatusAccumulator = field(default_factory=StatusAccumulator)
    last_tick_ms: int = 0
    """The encoders' `current_millis`: the HAL tick of the previous control tick."""
    button_pressed_ms: int = 0
    button_last_edge_ms: int = 0
    """The user button's debounce: edges within 200 ms of the last accepted one are ignored."""
    motors_button_last_ms: int = 0
    """The motors button's debounce: a press within 200 ms of the last accepted one is ignored."""
