"""Start-up profiles (TOML with [robot], [pid.left|right|cross], [led]), checked like the API."""

from __future__ import annotations

from pathlib import Path

from pydantic import ValidationError

from emulator.robot_profile import DEMO_PROFILE_PATH, load_profile
from protocol import Request

from .schemas import LedConfig, PidConfig, RobotConfig

__all__ = ["DEMO_PROFILE_PATH", "ProfileError", "load_requests"]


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
