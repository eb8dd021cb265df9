"""Robot profiles in TOML (robot, pid, led sections with the firmware's field names)."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from protocol import ConfigLed, ConfigPid, ConfigRobot, PidConstants

DEMO_PROFILE_PATH = Path(__file__).with_name("profiles") / "demo.toml"
"""Gains that move the emulated robot on the stock firmware at 1465 Hz (0.1-0.6 m/s track within
about 1 %), true geometry, ticks per revolution for the ×2 left and ×4 right encoders."""


@dataclass(frozen=True)
class Profile:
    """What a host configures before driving, as the three Config messages."""

    robot: ConfigRobot
    pid: ConfigPid
    led: ConfigLed


def _section(data: dict[str, Any], name: str) -> dict[str, Any]:
    """The table at a dotted name ("pid.left"), or a ValueError naming what is missing."""
    table: Any = data
    for part in name.split("."):
        table = table.get(part) if isinstance(table, dict) else None
    if not isinstance(table, dict):
        raise ValueError(f"profile has no [{name}] table")
    return table


def _build(kind: type, table: dict[str, Any], where: str) -> Any:
    """kind(**table), with a ValueError that names the table on missing or unknown fields."""
    try:
        return kind(**table)
    except TypeError as exc:
        raise ValueError(f"profile [{where}]: {exc}") from exc


def load_profile(path: str | Path = DEMO_PROFILE_PATH) -> Profile:
    """Read a profile file; ValueError on a missing table or field."""
    with open(path, "rb") as handle:
        data = tomllib.load(handle)
    robot = _build(ConfigRobot, _section(data, "robot"), "robot")
    gains = {
        side: _build(PidConstants, _section(data, f"pid.{side}"), f"pid.{side}")
        for side in ("left", "right", "cross")
    }
    led = _build(ConfigLed, _section(data, "led"), "led")
    return Profile(robot=robot, pid=ConfigPid(**gains), led=led)
