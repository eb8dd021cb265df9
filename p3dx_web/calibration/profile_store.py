"""The profile the board gets when next seen in Config: the corrected [robot] table in it.

The link pushes its profile (Config_Robot, Config_PID, Config_LED) whenever the board is next
seen in Config; the stock firmware takes Config_Robot only there and cannot leave Run for it
without a reset. So a correction replaces the profile's Config_Robot (pushed after the next
reset), is offered as TOML, and with `--profile FILE` is written back to that file (its other
lines and comments kept, the old file kept as FILE.bak).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

from p3dx_web.control.profile import load_requests
from p3dx_web.core.schemas import LedConfig, PidConfig, RobotConfig
from p3dx_web.safety.model import BoardModel
from protocol import ConfigLed, ConfigPid, ConfigRobot, Request

ROBOT_FIELDS = tuple(RobotConfig.model_fields)


def _value(value: float | int) -> str:
    return str(value) if isinstance(value, int) else repr(float(value))


def render(requests: list[Request]) -> str:
    """A profile TOML from Config requests (the firmware's field names)."""
    lines = ["# p3dx-web profile: pushed whenever the board is next seen in Config", ""]
    for request in requests:
        if isinstance(request, ConfigRobot):
            lines += ["[robot]", *(f"{k} = {_value(v)}"
                                   for k, v in RobotConfig.of(request).model_dump().items()), ""]
        elif isinstance(request, ConfigPid):
            for name, gains in PidConfig.of(request).model_dump().items():
                lines += [f"[pid.{name}]", *(f"{k} = {_value(v)}" for k, v in gains.items()), ""]
        elif isinstance(request, ConfigLed):
            lines += ["[led]", *(f"{k} = {_value(v)}"
                                 for k, v in LedConfig.of(request).model_dump().items()), ""]
    return "\n".join(lines)


def with_robot(text: str, robot: ConfigRobot) -> str:
    """text (a profile TOML) with its [robot] values replaced (trailing comments kept)."""
    values = {k: _value(v) for k, v in RobotConfig.of(robot).model_dump().items()}
    out: list[str] = []
    section: str | None = None
    seen: set[str] = set()

    def missing() -> list[str]:
        return [f"{k} = {v}" for k, v in values.items() if k not in seen]

    for line in text.splitlines():
        header = re.match(r"\s*\[([^\]]+)\]", line)
        if header:
            if section == "robot":
                out.extend(missing())
                seen.update(values)
            section = header.group(1).strip()
        elif section == "robot":
            match = re.match(r"(\s*)([A-Za-z_]+)(\s*=\s*)([^#]*?)(\s*#.*)?$", line)
            if match and match.group(2) in values:
                key = match.group(2)
                seen.add(key)
                line = f"{match.group(1)}{key}{match.group(3)}{values[key]}{match.group(5) or ''}"
        out.append(line)
    if section == "robot":
        out.extend(missing())
    elif "robot" not in {m.group(1).strip() for m in re.finditer(r"^\s*\[([^\]]+)\]", text, re.M)}:
        out += ["", "[robot]", *missing()]
    return "\n".join(out) + "\n"


class ProfileStore:
    """The link's profile and, with --profile, its file: both get a corrected Config_Robot."""

    def __init__(self, model: BoardModel, path: Path | None) -> None:
        self.model = model
        self.path = path

    def robot(self) -> ConfigRobot | None:
        """The Config_Robot the board gets at its next Config, if the profile has one."""
        return next((r for r in self.model.profile if isinstance(r, ConfigRobot)), None)

    def text(self) -> str:
        """The profile as TOML: the file's text when there is one, else rendered."""
        if self.path is not None:
            return self.path.read_text()
        return render(self.model.profile)

    def set_robot(self, robot: ConfigRobot) -> Path | None:
        """Use robot from the board's next Config on; the file written back, if any.
        OSError/ValueError (nothing changed) if the file cannot be written or read back."""
        written = None
        if self.path is not None:
            text = with_robot(self.path.read_text(), robot)
            fresh = self.path.with_name(self.path.name + ".new")
            fresh.write_text(text)
            try:
                checked = load_requests(fresh)  # it must load as the server will load it
                if next(r for r in checked if isinstance(r, ConfigRobot)) != robot:
                    raise ValueError("the profile written back does not read back the same")
                backup = self.path.with_name(self.path.name + ".bak")
                backup.write_text(self.path.read_text())
                os.replace(fresh, self.path)
            finally:
                fresh.unlink(missing_ok=True)
            written = self.path
        profile = [r for r in self.model.profile if not isinstance(r, ConfigRobot)]
        self.model.profile = [robot, *profile]  # one reference swap: the link reads it whole
        return written
