"""Message types, result codes and one frozen dataclass per message body (firmware names)."""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from typing import ClassVar


class MessageType(IntEnum):
    """`FMW_MessageType`: the frame's first byte."""

    None_ = 0  # "None" in the firmware; sent only with a UART error result
    Response = 1
    ModeChange_Config = 2
    ModeChange_Run = 3
    Config_Robot = 4
    Config_PID = 5
    Config_LED = 6
    Run_GetStatus = 7
    Run_SetVelocity = 8
    Emergency_Begin = 9
    Emergency_End = 10


class Result(IntEnum):
    """`FMW_Result`: the result byte of a Response."""

    Ok = 0
    Error_InvalidArguments = 1
    Error_Hal = 2
    Error_FaultPinTriggered = 3
    Error_UART_Crc = 4
    Error_UART_NegativeTimeout = 5
    Error_UART_ReceiveTimeoutElapsed = 6
    Error_UART_Parity = 7
    Error_UART_Frame = 8
    Error_UART_Noise = 9
    Error_UART_Overrun = 10
    Error_Encoder_InvalidTimer = 11
    Error_Encoder_NonPositiveTicksPerRevolution = 12
    Error_Encoder_NonPositiveWheelCircumference = 13
    Error_Encoder_GetTick = 14
    Error_Buzzer_Timer = 15
    Error_MessageHandler_InvalidState = 16
    Error_MessageHandler_Config_NonPositiveBaseline = 17
    Error_MessageHandler_Config_NonPositiveWheelCircumference = 18
    Error_MessageHandler_Config_NonPositiveTicksPerRevolution = 19
    Error_MessageHandler_Config_NonPositiveLEDUpdatePeriod = 20
    Error_Command_NotRecognized = 21
    Error_Command_NotAvailable = 22


@dataclass(frozen=True, slots=True)
class ModeChangeConfig:
    """Leave Run for Config."""

    type: ClassVar[MessageType] = MessageType.ModeChange_Config


@dataclass(frozen=True, slots=True)
class ModeChangeRun:
    """Leave Config for Run: starts encoders, motors and the control loop."""

    type: ClassVar[MessageType] = MessageType.ModeChange_Run


@dataclass(frozen=True, slots=True)
class ConfigRobot:
    """Robot geometry (Config mode only)."""

    baseline: float
    wheel_circumference_left: float
    wheel_circumference_right: float
    ticks_per_revolution_left: int
    ticks_per_revolution_right: int
    type: ClassVar[MessageType] = MessageType.Config_Robot


@dataclass(frozen=True, slots=True)
class PidConstants:
    """`FMW_PidConstants`: one controller's gains."""

    proportional: float
    integral: float
    derivative: float


@dataclass(frozen=True, slots=True)
class ConfigPid:
    """The three controllers' gains (Config mode only)."""

    left: PidConstants
    right: PidConstants
    cross: PidConstants
    type: ClassVar[MessageType] = MessageType.Config_PID


@dataclass(frozen=True, slots=True)
class ConfigLed:
    """Battery LED thresholds in volts and its update period in ms (Config mode only)."""

    voltage_red: float
    voltage_orange: float
    voltage_hysteresis: float
    update_period: int
    type: ClassVar[MessageType] = MessageType.Config_LED


@dataclass(frozen=True, slots=True)
class RunGetStatus:
    """Ask for a status Response (Run mode only)."""

    type: ClassVar[MessageType] = MessageType.Run_GetStatus


@dataclass(frozen=True, slots=True)
class RunSetVelocity:
    """Set the body velocity in m/s and rad/s; answered with a status (Run mode only)."""

    linear: float
    angular: float
    type: ClassVar[MessageType] = MessageType.Run_SetVelocity


@dataclass(frozen=True, slots=True)
class EmergencyBegin:
    """Enter Emergency: motors stop, the previous mode is remembered."""

    type: ClassVar[MessageType] = MessageType.Emergency_Begin


@dataclass(frozen=True, slots=True)
class EmergencyEnd:
    """Leave Emergency back to the remembered mode."""

    type: ClassVar[MessageType] = MessageType.Emergency_End


@dataclass(frozen=True, slots=True)
class Response:
    """The firmware's only answer; `type` is Response, or None_ after a UART error."""

    ticks_left: int = 0
    ticks_right: int = 0
    position_x: float = 0.0
    position_y: float = 0.0
    orientation_x: float = 0.0
    orientation_y: float = 0.0
    velocity_linear: float = 0.0
    velocity_angular: float = 0.0
    delta_millis: int = 0
    result: Result | int = Result.Ok
    type: MessageType = MessageType.Response


def result_name(code: int) -> str:
    """The firmware's name of a result code (`Unknown_<code>` for one it does not define)."""
    member = _RESULTS.get(int(code))
    return member.name if member is not None else f"Unknown_{int(code)}"


_RESULTS = {int(member): member for member in Result}

Request = (
    ModeChangeConfig
    | ModeChangeRun
    | ConfigRobot
    | ConfigPid
    | ConfigLed
    | RunGetStatus
    | RunSetVelocity
    | EmergencyBegin
    | EmergencyEnd
)
Message = Request | Response
