"""One-line start-up errors in the operator's words: the flag (or env var, or file key) named,
what is allowed, and why."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from annotated_types import Ge, Gt, Le, Lt
from pydantic import ValidationError
from pydantic_settings import BaseSettings

WHY: dict[str, str] = {
    "max_linear": "m/s: the Pioneer-3DX's top speed is 1.2 m/s, and a typo here must not "
                  "become a wild robot",
    "max_angular": "rad/s: the Pioneer-3DX turns at most 5.2 rad/s (about 300 °/s)",
    "max_linear_accel": "m/s²", "max_angular_accel": "rad/s²",
    "poll_hz": "Hz: one status exchange takes about 7 ms at 115200 baud, so at most 140 a second",
    "command_timeout": "s: how long a velocity command lasts unless renewed",
    "ros2_command_timeout": "s: how long a ROS 2 Twist lasts unless renewed",
    "transaction_timeout": "s: how long the link waits for one answer",
    "control_hz": "Hz: the board's control-loop rate",
    "port": "a TCP port number (0: any free one)", "viser_port": "a TCP port number",
    "foxglove_port": "a TCP port number", "replay_speed": "× real time",
    "ros2_domain_id": "ROS 2 domain ids are 0–232",
    "record_max_bytes": "bytes: at least 1 MiB per file",
    "record_quota_bytes": "bytes: at least 1 MiB",
    "record_max_seconds": "s: how long one recording file runs",
}


def source_name(field: str, from_flags: Iterable[str]) -> str:
    """`--max-linear` when the value came from a flag, else its env var `P3DX_MAX_LINEAR`."""
    if field in set(from_flags):
        flag = {"replay_speed": "speed", "record_dir": "record"}.get(field, field)
        return "--" + flag.replace("_", "-")
    return "P3DX_" + field.upper()


def allowed(settings_type: type[BaseSettings], field: str) -> str:
    """The range a numeric field accepts, in words ("above 0 and at most 1.2")."""
    info = settings_type.model_fields.get(field)
    words: list[str] = []
    for rule in info.metadata if info is not None else []:
        if isinstance(rule, Gt):
            words.append(f"above {rule.gt:g}")
        elif isinstance(rule, Ge):
            words.append(f"at least {rule.ge:g}")
        elif isinstance(rule, Lt):
            words.append(f"below {rule.lt:g}")
        elif isinstance(rule, Le):
            words.append(f"at most {rule.le:g}")
    return " and ".join(words)


def settings_error(exc: ValidationError, settings_type: type[BaseSettings],
                   from_flags: Iterable[str]) -> str:
    """The first problem of a Settings ValidationError as one line (the rest follow with ';')."""
    flags = list(from_flags)
    return "; ".join(_one(error, settings_type, flags) for error in exc.errors())


def _one(error: Any, settings_type: type[BaseSettings], flags: list[str]) -> str:
    loc = [str(part) for part in error["loc"]]
    message = str(error["msg"]).removeprefix("Value error, ")
    if not loc:  # a rule across fields: its message names them
        return message
    field = loc[0]
    name = source_name(field, flags)
    value = error.get("input")
    shown = f"{name} {value}" if isinstance(value, (str, int, float)) else name
    span = allowed(settings_type, field)
    why = WHY.get(field)
    if error["type"] in ("float_parsing", "int_parsing", "float_type", "int_type"):
        kind = "a whole number" if error["type"].startswith("int") else "a number"
        return f"{shown}: must be {kind}" + (f" {span}" if span else "") + \
            (f" ({why})" if why else "")
    if span and error["type"] in ("greater_than", "greater_than_equal", "less_than",
                                  "less_than_equal", "finite_number"):
        return f"{shown}: must be {span}" + (f" ({why})" if why else "")
    return f"{shown}: {message[0].lower()}{message[1:]}" + (f" ({why})" if why else "")
