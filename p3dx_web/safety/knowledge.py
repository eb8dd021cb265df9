"""The pieces of what the server knows about the board, each a small value (`model.py` keeps
them): the setpoint it holds, the configuration in force, whether the wheels follow, and the
whole as one immutable `BoardState` snapshot."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

from p3dx_web.core.types import RobotMode
from p3dx_web.safety.hazards import Blocker, Hazard
from protocol import DEFAULT_LED, DEFAULT_PID, DEFAULT_ROBOT, ConfigLed, ConfigPid, ConfigRobot

STUCK_AFTER = 0.3
"""s of a non-zero command with still wheels before "the wheels do not follow"."""
MIN_LINEAR, MIN_ANGULAR = 0.02, 0.05
"""A command below both is zero for the wheel check (m/s, rad/s)."""
FOLLOWING = 0.25
"""The wheels follow when they turn at this share of the command or more."""


class Held(StrEnum):
    """What the board holds as its setpoint, as far as the server knows."""

    ZERO = "zero"
    VALUE = "value"
    UNKNOWN = "unknown"


@dataclass(frozen=True, slots=True)
class Setpoint:
    """The board's setpoint (it keeps it through Emergency and Config; only Run can zero it)."""

    held: Held = Held.UNKNOWN
    linear: float = 0.0
    angular: float = 0.0

    @classmethod
    def of(cls, linear: float, angular: float) -> Setpoint:
        """The setpoint the board accepted."""
        if linear == 0.0 and angular == 0.0:
            return cls(Held.ZERO)
        return cls(Held.VALUE, linear, angular)

    @property
    def moving(self) -> bool:
        """A known non-zero setpoint."""
        return self.held is Held.VALUE


class Origin(StrEnum):
    """Where a configuration in force comes from."""

    ACCEPTED = "accepted"
    """The board accepted it (Ok) and has not been reset since, as far as known."""
    DEFAULTS = "defaults"
    """The firmware's power-up defaults, after a known reset."""
    UNKNOWN = "unknown"
    """The server has not configured this board since it started."""


@dataclass
class ConfigInForce:
    """The configuration the board runs with (it cannot be read back)."""

    robot: ConfigRobot = DEFAULT_ROBOT
    pid: ConfigPid = DEFAULT_PID
    led: ConfigLed = DEFAULT_LED
    origin: dict[str, Origin] = field(default_factory=lambda: dict.fromkeys(
        ("robot", "pid", "led"), Origin.UNKNOWN))

    def accept(self, kind: str, request: ConfigRobot | ConfigPid | ConfigLed) -> None:
        """The board answered Ok to request."""
        setattr(self, kind, request)
        self.origin[kind] = Origin.ACCEPTED

    def reset(self) -> None:
        """A known reset: the power-up defaults are in force."""
        self.robot, self.pid, self.led = DEFAULT_ROBOT, DEFAULT_PID, DEFAULT_LED
        self.origin = dict.fromkeys(self.origin, Origin.DEFAULTS)

    @property
    def configured(self) -> bool | None:
        """False: the power-up gains are in force (it barely moves); None: unknown."""
        if self.origin["pid"] is Origin.UNKNOWN:
            return None
        return self.pid != DEFAULT_PID


class WheelWatch:
    """Whether the wheels follow a non-zero command (status answers in Run, timed)."""

    def __init__(self) -> None:
        self.follow: bool | None = None
        """None: nothing to judge (no non-zero command in Run)."""
        self._still_since: float | None = None

    def clear(self) -> None:
        """Out of Run, or nothing known: no judgement."""
        self.follow, self._still_since = None, None

    def observe(self, command: Setpoint, linear: float, angular: float, now: float) -> bool:
        """One status answer's measured speeds under command; True if `follow` changed."""
        before = self.follow
        wants_linear = abs(command.linear) >= MIN_LINEAR
        wants_angular = abs(command.angular) >= MIN_ANGULAR
        if not command.moving or not (wants_linear or wants_angular):
            self.clear()
        elif ((wants_linear and abs(linear) >= FOLLOWING * abs(command.linear))
              or (wants_angular and abs(angular) >= FOLLOWING * abs(command.angular))):
            self.follow, self._still_since = True, None
        elif self._still_since is None:
            self._still_since = now
        elif now - self._still_since > STUCK_AFTER:
            self.follow = False
        return self.follow is not before


@dataclass(frozen=True, slots=True)
class BoardState:
    """One snapshot of the model: what `StateChanged` carries and the API shows."""

    connected: bool
    mode: RobotMode
    latched: bool
    latch_source: str | None
    generation: int
    hazard: Hazard | None
    setpoint: Setpoint
    config_origin: dict[str, Origin]
    configured: bool | None
    wheels_follow: bool | None
    blocker: Blocker | None
    warnings: tuple[str, ...]

    def as_dict(self) -> dict[str, Any]:
        """The API's form."""
        hazard = self.hazard
        return {
            "connected": self.connected, "mode": self.mode.value,
            "latched": self.latched, "latch_source": self.latch_source,
            "generation": self.generation,
            "hazard": None if hazard is None else {
                "code": hazard.code, "message": hazard.message,
                "needs_reset": hazard.needs_reset, "may_drive": hazard.may_drive},
            "setpoint": {"held": self.setpoint.held.value, "linear": self.setpoint.linear,
                         "angular": self.setpoint.angular},
            "config_origin": {k: v.value for k, v in self.config_origin.items()},
            "configured": self.configured, "wheels_follow": self.wheels_follow,
            "blocker": None if self.blocker is None else self.blocker.as_dict(),
            "warnings": list(self.warnings),
        }
