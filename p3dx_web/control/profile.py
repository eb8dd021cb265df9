"""Start-up profiles (TOML with [robot], [pid.left|right|cross], [led]), checked like the API."""

from __future__ import annotations

import tomllib
import warnings
from dataclasses import fields
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from emulator.robot_profile import DEMO_PROFILE_PATH, load_profile
from p3dx_web.core.schemas import LedConfig, PidConfig, RobotConfig
from p3dx_web.odometry.reckoner import ErrorModel
from protocol import ConfigLed, ConfigRobot, PidConstants, Request

__all__ = ["DEMO_PROFILE_PATH", "ProfileError", "check_demo_profile", "load_emulator_values",
           "load_error_model", "load_requests"]


class ProfileError(ValueError):
    """A profile file is missing, malformed, or holds values the firmware would refuse."""


TABLES: dict[str, type] = {"robot": ConfigRobot, "pid.left": PidConstants,
                           "pid.right": PidConstants, "pid.cross": PidConstants,
                           "led": ConfigLed}
"""Each table a profile needs, with the firmware message whose fields it holds."""
EXAMPLE = "emulator/profiles/demo.toml is a complete one"


def load_requests(path: str | Path) -> list[Request]:
    """The Config_Robot, Config_PID, Config_LED requests of a profile; ProfileError if bad."""
    check_tables(path)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # pydantic's serializer warning on a bad value
            profile = load_profile(path)
            robot = RobotConfig.model_validate(RobotConfig.of(profile.robot).model_dump())
            pid = PidConfig.model_validate(PidConfig.of(profile.pid).model_dump())
            led = LedConfig.model_validate(LedConfig.of(profile.led).model_dump())
    except ValidationError as exc:
        raise ProfileError(f"profile {path}: {_value_problem(exc)}") from exc
    except (OSError, ValueError, TypeError) as exc:
        raise ProfileError(f"profile {path}: {exc}") from exc
    return [robot.to_message(), pid.to_message(), led.to_message()]


def check_tables(path: str | Path) -> None:
    """ProfileError naming the table and key when one is missing, unknown or not a table."""
    try:
        with open(path, "rb") as handle:
            data = tomllib.load(handle)
    except OSError as exc:
        raise ProfileError(f"profile {path}: cannot read it ({exc.strerror or exc})") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ProfileError(f"profile {path} is not valid TOML: {exc}") from exc
    for name, kind in TABLES.items():
        table: Any = data
        for part in name.split("."):
            table = table.get(part) if isinstance(table, dict) else None
        message = {ConfigRobot: "Config_Robot", ConfigLed: "Config_LED"}.get(
            kind, "Config_PID's gains")
        needed = [f.name for f in fields(kind)]
        if not isinstance(table, dict):
            raise ProfileError(f"profile {path}: no [{name}] table: a profile holds the whole "
                               f"{message} the board is sent ({', '.join(needed)}); {EXAMPLE}")
        missing = [key for key in needed if key not in table]
        unknown = sorted(set(table) - set(needed))
        if unknown:
            raise ProfileError(f"profile {path}: [{name}] has no key {', '.join(unknown)}; "
                               f"its keys are {', '.join(needed)} (the firmware's names)")
        if missing:
            raise ProfileError(f"profile {path}: [{name}] is missing {', '.join(missing)}: the "
                               f"board takes {message} whole, so every key is needed; {EXAMPLE}")


KEY_MEANING = {
    "baseline": "m between the wheels: the board's odometry and wheel speeds divide by it",
    "wheel_circumference_left": "m the left wheel rolls per turn",
    "wheel_circumference_right": "m the right wheel rolls per turn",
    "ticks_per_revolution_left": "encoder counts per left wheel turn; the stock board counts ×2",
    "ticks_per_revolution_right": "encoder counts per right wheel turn; the stock board counts "
                                  "×4",
    "voltage_red": "V", "voltage_orange": "V", "voltage_hysteresis": "V",
    "update_period": "ms between two LED updates",
}
"""What a profile key is, said after a refused value."""


def _value_problem(exc: ValidationError) -> str:
    """A schema's refusal as '[table] key = value: why' (the first one)."""
    error = exc.errors()[0]
    table = {"RobotConfig": "robot", "PidConfig": "pid", "LedConfig": "led"}.get(
        exc.title, exc.title)
    loc = [str(part) for part in error["loc"]]
    if table == "pid" and len(loc) > 1:
        table, loc = f"pid.{loc[0]}", loc[1:]
    key = ".".join(loc)
    where = f"[{table}] {key} = {error.get('input')!r}" if key else f"[{table}]"
    ctx = error.get("ctx") or {}
    bounds = {"greater_than": "above", "greater_than_equal": "at least", "less_than": "below",
              "less_than_equal": "at most"}
    meaning = KEY_MEANING.get(loc[-1] if loc else "")
    why = f" ({meaning})" if meaning else ""
    if error["type"] in bounds and ctx:
        bound = next(iter(ctx.values()))
        if error["type"] == "greater_than_equal" and 0 < bound < 1e-30:  # float32's least
            return f"{where}: must be above 0{why}"
        return f"{where}: must be {bounds[error['type']]} {bound:g}{why}"
    if error["type"].startswith("int_"):
        return f"{where}: must be a whole number{why}"
    if error["type"].startswith("led_"):  # the schema's own words already say the unit
        why = ""
    return f"{where}: {str(error['msg']).removeprefix('Value error, ')}{why}"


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
