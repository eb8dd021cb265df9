"""Start-up profiles (TOML with [robot], [pid.left|right|cross], [led]), checked like the API."""

from __future__ import annotations

import tomllib
from dataclasses import fields
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from emulator.robot_profile import DEMO_PROFILE_PATH, load_profile
from p3dx_web.core.schemas import LedConfig, PidConfig, RobotConfig
from p3dx_web.odometry.reckoner import ErrorModel
from protocol import Request

__all__ = ["DEMO_PROFILE_PATH", "ProfileError", "check_demo_profile", "load_emulator_values",
           "load_error_model", "load_requests"]


class ProfileError(ValueError):
    """A profile file is missing, malformed, or holds values the firmware would refuse."""


def load_requests(path: str | Path) -> list[Request]:
    """The Config_Robot, Config_PID, Config_LED requests of a profile; ProfileError if bad."""
    try:
        profile = load_profile(path)
        robot = RobotConfig.model_validate(RobotConfig.of(profile.robot).model_dump())
        pid = PidConfig.model_validate(PidConfig.of(profile.pid).model_dump())
        led = LedConfig.model_validate(LedConfig.of(profile.led).model_dump())
    except (OSError, ValueError, TypeError, ValidationError) as exc:
        raise ProfileError(f"profile {path}: {exc}") from exc
    return [robot.to_message(), pid.to_message(), led.to_message()]


def _table(path: str | Path, name: str) -> dict[str, Any]:
    """The optional [name] table of a TOML file ({} when absent); ProfileError if unreadable."""
    try:
        with open(path, "rb") as handle:
            data = tomllib.load(handle)
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ProfileError(f"profile {path}: {exc}") from exc
    table = data.get(name, {})
    if not isinstance(table, dict):
        raise ProfileError(f"profile {path}: [{name}] must be a table")
    return table


def load_error_model(path: str | Path | None) -> ErrorModel:
    """The odometry noise coefficients of a profile's optional [odometry] table."""
    table = _table(path, "odometry") if path is not None else {}
    known = {f.name for f in fields(ErrorModel)}
    unknown = sorted(set(table) - known)
    if unknown:
        raise ProfileError(f"profile {path}: unknown [odometry] fields {', '.join(unknown)} "
                           f"(known: {', '.join(sorted(known))})")
    try:
        return ErrorModel(**{k: float(v) for k, v in table.items()})
    except (TypeError, ValueError) as exc:
        raise ProfileError(f"profile {path}: [odometry]: {exc}") from exc


def load_emulator_values(path: str | Path) -> dict[str, Any]:
    """The [emulator] table of a demo profile: EmulatorConfig fields (the physical robot)."""
    table = _table(path, "emulator")
    if not table:
        raise ProfileError(f"demo profile {path}: no [emulator] table")
    return table


def check_demo_profile(path: str | Path) -> None:
    """ProfileError unless path's [emulator] table makes a valid EmulatorConfig."""
    from emulator import EmulatorConfig

    try:
        EmulatorConfig.from_mapping(load_emulator_values(path))
    except (TypeError, ValueError) as exc:
        if isinstance(exc, ProfileError):
            raise
        raise ProfileError(f"demo profile {path}: {exc}") from exc
