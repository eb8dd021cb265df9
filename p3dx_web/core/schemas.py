"""API schemas (pydantic), separate from the protocol dataclasses; SI units, REP-103.

Bounds mirror what the wire and the firmware accept, so bad input is a 422 before anything
is sent: floats must be finite and fit f32, the LED period must fit u32 and be positive,
geometry must be positive (the firmware would answer 17/18/19/20 otherwise). Stricter still
where the firmware accepts what it cannot survive (firmware.md, "What the code really does"):
ticks per revolution below 2^31 (item 12: stored as i32), LED red and orange voltages above
0 and hysteresis at least 0 (item 7: its LED init refuses them at ModeChange_Run, for good).
The LED's red threshold must be below its orange one: the firmware does not check it, but
with red at or above orange the LED skips orange (it is a typo, not a setting).
"""

from __future__ import annotations

import itertools
import math
from typing import Annotated, Any, Literal

from pydantic import AfterValidator, BaseModel, BeforeValidator, ConfigDict, Field, model_validator
from pydantic_core import PydanticCustomError

from protocol import ConfigLed, ConfigPid, ConfigRobot, PidConstants

F32_MAX = 3.4028234663852886e38
U32_MAX = 2**32 - 1
I32_MAX = 2**31 - 1
F32_MIN_POSITIVE = 1.401298464324817e-45
"""The smallest float32 above 0: anything smaller is 0 on the wire."""


def _fits_float32(value: float) -> float:
    """value, if a float32 can hold it (one plain message instead of a 39-digit bound)."""
    if abs(value) > F32_MAX:
        raise PydanticCustomError("float32", "must fit a float32 (magnitude at most 3.4e38)")
    return value


_F32_SCHEMA = {"minimum": -F32_MAX, "maximum": F32_MAX}
F32 = Annotated[float, Field(allow_inf_nan=False, json_schema_extra=_F32_SCHEMA),
                AfterValidator(_fits_float32)]
PositiveF32 = Annotated[float, Field(gt=0.0, allow_inf_nan=False,
                                     json_schema_extra={"maximum": F32_MAX}),
                        AfterValidator(_fits_float32)]


def integral_float_as_int(value: Any) -> Any:
    """19150.0 is the JSON integer 19150 (JSON Schema agrees); 1.5, "2" and true stay refused."""
    if isinstance(value, float) and value.is_integer():
        return int(value)
    return value


PositiveU32 = Annotated[int, Field(gt=0, le=U32_MAX, strict=True),
                        BeforeValidator(integral_float_as_int)]
TicksPerRevolution = Annotated[
    int, Field(gt=0, le=I32_MAX, strict=True,
               description="below 2^31: the firmware stores it as a signed 32-bit value"),
    BeforeValidator(integral_float_as_int)]
def _led_voltage(value: float) -> float:
    """A LED threshold: above 0 V as a float32 holds it (one plain message, not the bound)."""
    if value < F32_MIN_POSITIVE:
        raise PydanticCustomError(
            "led_voltage", "must be above 0 V (the board cannot enter Run with 0 V or less)")
    return value


def _led_hysteresis(value: float) -> float:
    """The LED hysteresis: 0 V or more."""
    if value < 0.0:
        raise PydanticCustomError("led_hysteresis", "must be 0 V or more")
    return value


LedVoltage = Annotated[float, Field(allow_inf_nan=False,
                                    json_schema_extra={"minimum": F32_MIN_POSITIVE,
                                                       "maximum": F32_MAX},
                                    description="V, above 0 (as a float32): the firmware stores"
                                                " 0 or less but then cannot enter Run until reset"),
                       AfterValidator(_fits_float32), AfterValidator(_led_voltage)]
LedHysteresis = Annotated[float, Field(allow_inf_nan=False,
                                       json_schema_extra={"minimum": 0.0, "maximum": F32_MAX},
                                       description="V, 0 or more (as the LED init)"),
                          AfterValidator(_fits_float32), AfterValidator(_led_hysteresis)]


class Strict(BaseModel):
    """Base of request bodies: unknown fields, NaN/inf, "1" for 1 and 1 for true are errors."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True)


class ResultBody(BaseModel):
    """The firmware's answer: its Result name and numeric code."""

    result: str
    code: int


class ModeAnswer(ResultBody):
    """The answer to a mode change; `note` when nothing had to be sent."""

    note: str | None = None


class ModeRequest(Strict):
    """Switch the firmware between Config and Run."""

    mode: Literal["run", "config"]


class EmergencyRequest(Strict):
    """Latch (true) or release (false) the emergency stop.

    `client`: the dashboard's teleop client id, so the e-stop's source can be named to the
    operator (this page / another page); REST clients leave it out (source `api`).
    """

    active: bool
    client: Annotated[str | None, Field(max_length=32, pattern=r"^[0-9A-Za-z_-]+$")] = None
    board_reset: bool = False
    """With a release: the board was reset (power-cycled) since it left Run by itself, so it
    is not driving in Config (the server cannot tell a reset from the button's long press).
    Not read when latching."""


class VelocityRequest(Strict):
    """A body velocity command, held until renewed or expired (command timeout).

    Its magnitude is checked against the server's limits (`GET /api/info` → `limits`), with
    one message naming the limit in force, whatever the value.
    """

    linear: Annotated[float, Field(allow_inf_nan=False, description="m/s, at most max_linear")]
    angular: Annotated[float, Field(allow_inf_nan=False,
                                    description="rad/s, at most max_angular")]


class RobotConfig(Strict):
    """Robot geometry: metres and encoder ticks per wheel revolution."""

    baseline: PositiveF32
    wheel_circumference_left: PositiveF32
    wheel_circumference_right: PositiveF32
    ticks_per_revolution_left: TicksPerRevolution
    ticks_per_revolution_right: TicksPerRevolution

    def to_message(self) -> ConfigRobot:
        """The Config_Robot request."""
        return ConfigRobot(**self.model_dump())

    @classmethod
    def of(cls, message: ConfigRobot) -> RobotConfig:
        """From an accepted Config_Robot."""
        return cls.model_construct(**{k: getattr(message, k) for k in cls.model_fields})


class PidGains(Strict):
    """One controller's gains."""

    proportional: F32
    integral: F32
    derivative: F32


class PidConfig(Strict):
    """The left, right and cross wheel controllers' gains."""

    left: PidGains
    right: PidGains
    cross: PidGains

    def to_message(self) -> ConfigPid:
        """The Config_PID request."""
        return ConfigPid(*(PidConstants(**g.model_dump()) for g in (self.left, self.right,
                                                                   self.cross)))

    @classmethod
    def of(cls, message: ConfigPid) -> PidConfig:
        """From an accepted Config_PID."""
        def gains(p: PidConstants) -> PidGains:
            return PidGains.model_construct(
                proportional=p.proportional, integral=p.integral, derivative=p.derivative
            )
        return cls.model_construct(
            left=gains(message.left), right=gains(message.right), cross=gains(message.cross)
        )


class LedConfig(Strict):
    """Battery LED thresholds (V) and update period (ms)."""

    voltage_red: LedVoltage
    voltage_orange: LedVoltage
    voltage_hysteresis: LedHysteresis
    update_period: PositiveU32

    @model_validator(mode="after")
    def _red_below_orange(self) -> LedConfig:
        """Red is the lower threshold: red at or above orange leaves no orange band."""
        if self.voltage_red >= self.voltage_orange:
            raise PydanticCustomError(
                "led_order",
                "voltage_red ({red} V) must be below voltage_orange ({orange} V): the LED "
                "turns orange below voltage_orange and red below voltage_red",
                {"red": f"{self.voltage_red:g}", "orange": f"{self.voltage_orange:g}"})
        return self

    def to_message(self) -> ConfigLed:
        """The Config_LED request."""
        return ConfigLed(**self.model_dump())

    @classmethod
    def of(cls, message: ConfigLed) -> LedConfig:
        """From an accepted Config_LED."""
        return cls.model_construct(**{k: getattr(message, k) for k in cls.model_fields})


class Command(BaseModel):
    """The velocity last put on the wire and its source (None: held zero / server)."""

    linear: float
    angular: float
    source: str | None


class VelocityAnswer(ResultBody):
    """The firmware's answer to the SetVelocity that carried a command, and what was sent."""

    command: Command
    driving: bool = Field(description=(
        "false when a higher-priority source drives instead, or while the wheels do not "
        "follow the command (`warning` says so)"))
    configured: bool | None = Field(None, description=(
        "false: the PID gains in force are the firmware's power-up defaults (after a known "
        "reset, or set so), which barely move the robot; null: unknown (not set since the "
        "server started)"))
    warning: str | None = Field(None, description="why the robot may not move, if it may not")


Coordinate = Annotated[float, Field(ge=-1e6, le=1e6, allow_inf_nan=False)]


class OdometryReset(Strict):
    """The host pose to restart from (m, m, rad; the origin when left out)."""

    x: Coordinate = 0.0
    y: Coordinate = 0.0
    theta: Coordinate = 0.0


MAX_DISTANCE = 100.0
"""m: the longest drive, goto leg or path a motion accepts (a typo must not be a runaway)."""
MAX_TURN = 20.0 * 3.141592653589793
"""rad: ten whole turns."""
MAX_WAYPOINTS = 1000
MotionCoordinate = Annotated[float, Field(ge=-MAX_DISTANCE, le=MAX_DISTANCE, allow_inf_nan=False,
                                    description="m, odom frame")]
Angle = Annotated[float, Field(ge=-MAX_TURN, le=MAX_TURN, allow_inf_nan=False,
                               description="rad, CCW positive")]
MotionSpeed = Annotated[float | None, Field(gt=0.0, le=5.2, allow_inf_nan=False)]


class MotionBase(Strict):
    """Optional speed limits for one motion, at most the server's (m/s, rad/s)."""

    max_linear: MotionSpeed = None
    max_angular: MotionSpeed = None


class DriveMotion(MotionBase):
    """Drive straight on by distance m (negative: backwards)."""

    kind: Literal["drive"]
    distance: MotionCoordinate


class TurnMotion(MotionBase):
    """Turn in place by angle rad (CCW positive; 2π is a whole turn)."""

    kind: Literal["turn"]
    angle: Angle


class GotoMotion(MotionBase):
    """Go to (x, y) in the odom frame; then face theta if given."""

    kind: Literal["goto"]
    x: MotionCoordinate
    y: MotionCoordinate
    theta: Angle | None = None


Waypoint = Annotated[list[MotionCoordinate],
                     Field(min_length=2, max_length=2, description="[x, y] m")]


class PathMotion(MotionBase):
    """Follow waypoints [[x, y], ...] in order (pure pursuit), stopping on the last."""

    kind: Literal["path"]
    waypoints: Annotated[list[Waypoint], Field(min_length=1, max_length=MAX_WAYPOINTS)]

    @model_validator(mode="after")
    def _not_too_long(self) -> PathMotion:
        """A path longer than MAX_DISTANCE (between its waypoints) is refused."""
        length = sum(math.dist(a, b) for a, b in itertools.pairwise(self.waypoints))
        if length > MAX_DISTANCE:
            raise ValueError(f"the path is {length:.1f} m long; at most {MAX_DISTANCE:g} m")
        return self


MotionRequest = Annotated[DriveMotion | TurnMotion | GotoMotion | PathMotion,
                          Field(discriminator="kind")]


class MotionStarted(BaseModel):
    """A motion was started: its id, running."""

    id: str
    state: Literal["running"]


class MotionStatus(BaseModel):
    """The current or last motion."""

    id: str
    kind: Literal["drive", "turn", "goto", "path"]
    state: Literal["running", "done", "cancelled", "failed"]
    reason: str | None = Field(description="why it ended (None while running)")
    started: float = Field(description="Unix time it was started")
    elapsed: float | None = Field(description="s since its first step, or its duration")
    ideal_time: float | None = Field(description="s the plan takes at the limits, rest to rest")
    progress: float = Field(description="0..1")
    remaining_distance: float | None = Field(description="m")
    remaining_angle: float | None = Field(description="rad")
    closest: list[float] | None = Field(None, description="path: closest approach to each "
                                                          "waypoint so far (m)")


def config_body(robot: ConfigRobot, pid: ConfigPid, led: ConfigLed) -> dict[str, dict[str, Any]]:
    """An accepted configuration as the API shows it, by kind (SI units, API names)."""
    return {"robot": RobotConfig.of(robot).model_dump(), "pid": PidConfig.of(pid).model_dump(),
            "led": LedConfig.of(led).model_dump()}
