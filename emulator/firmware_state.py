"""What the firmware keeps between messages: its mode, configuration, setpoints, accumulators."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum

from protocol import ConfigLed, ConfigRobot, PidConstants


class Mode(IntEnum):
    """The firmware's modes; Config at power-up."""

    CONFIG = 1
    RUN = 2
    EMERGENCY = 3


DEFAULT_GAINS = PidConstants(0.1, 0.1, 0.1)
DEFAULT_ROBOT = ConfigRobot(0.3, 0.2 * math.pi, 0.2 * math.pi, 19150, 19150)
DEFAULT_LED = ConfigLed(11.5, 12.5, 0.05, 200)


@dataclass
class StatusAccumulator:
    """What a status Response reports since the previous one: ticks and milliseconds."""

    ticks_left: int = 0
    ticks_right: int = 0
    last_ms: int = 0


@dataclass
class FirmwareState:
    """Everything the firmware keeps between messages (all of it survives mode changes)."""

    mode: Mode = Mode.CONFIG
    previous_mode: Mode = Mode.CONFIG
    robot: ConfigRobot = DEFAULT_ROBOT
    led: ConfigLed = DEFAULT_LED
    setpoints: tuple[float, float] = (0.0, 0.0)
    cross_setpoint: float = 0.0
    speeds: tuple[float, float] = (0.0, 0.0)
    control_running: bool = False
    motors_were_running: bool = False
    status: StatusAccumulator = field(default_factory=StatusAccumulator)
    last_tick_ms: int = 0
