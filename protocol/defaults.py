"""The firmware's power-up configuration (firmware.md, "Defaults at power-up"), in one place."""

from __future__ import annotations

import math

from .messages import ConfigLed, ConfigPid, ConfigRobot, PidConstants

DEFAULT_GAINS = PidConstants(0.1, 0.1, 0.1)
"""Every controller's gains at power-up (far too small to move the robot)."""
DEFAULT_ROBOT = ConfigRobot(0.3, 0.2 * math.pi, 0.2 * math.pi, 19150, 19150)
DEFAULT_PID = ConfigPid(DEFAULT_GAINS, DEFAULT_GAINS, DEFAULT_GAINS)
DEFAULT_LED = ConfigLed(11.5, 12.5, 0.05, 200)
