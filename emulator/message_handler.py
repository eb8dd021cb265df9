"""`message_handler` (main.c): what each message does in Config and Run, as one table.

Each handler takes (firmware, message, HAL tick in ms) and returns the answer. Where the
stock firmware and the fixed one differ, the handler says so (firmware.md, "What the code
really does", item numbers in brackets).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import TYPE_CHECKING

from protocol import (
    ConfigLed,
    ConfigPid,
    ConfigRobot,
    MessageType,
    Response,
    Result,
    RunSetVelocity,
)
from protocol.messages import Message

from .control import F32
from .firmware_state import Mode, StatusAccumulator

if TYPE_CHECKING:
    from .firmware import Firmware

Handler = Callable[["Firmware", Message, int], Response]


def wrap_i32(value: int) -> int:
    """Two's-complement wrap to int32 (the accumulators and ticks per revolution are int32_t)."""
    return (value + 2**31) % 2**32 - 2**31


def led_config_valid(led: ConfigLed) -> bool:
    """What `fmw_led_init` accepts: red > 0, orange > 0, hysteresis ≥ 0 (NaN passes)."""
    return not (led.voltage_red <= 0 or led.voltage_orange <= 0 or led.voltage_hysteresis < 0)


def mode_run(fw: Firmware, _: Message, now_ms: int) -> Response:
    """Config → Run: encoders, motors, LED, then the control loop; each step can fail half-way.

    A failed step leaves the earlier ones running: after a bad LED config (7) the encoders
    stay started, so every later ModeChange_Run fails `Error_Hal`.
    """
    for step in (fw.encoders_init, fw.motors_init, fw.led_init):
        result = step(now_ms)
        if result is not Result.Ok:
            return Response(result=result)
    fw.state.control_running = True
    fw.transition(Mode.RUN)
    return Response()


def mode_config(fw: Firmware, _: Message, now_ms: int) -> Response:
    """Run → Config. Stock (1): `fmw_led_deinit`'s check is inverted, so after stopping the
    encoders and motors it answers `Error_Hal` and the mode stays Run, the loop running."""
    hw = fw.hw
    for motor in hw.motors:
        motor.stop()
    for encoder in hw.encoders:
        encoder.reset()
    for encoder in hw.encoders:
        encoder.stop()
    for motor in hw.motors:
        motor.disable()
    if not led_config_valid(fw.state.led):
        return Response(result=Result.Error_InvalidArguments)
    hw.led.stop()
    if not fw.fixed:
        return Response(result=Result.Error_Hal)
    fw.state.control_running = False
    fw.transition(Mode.CONFIG)
    return Response()


def config_robot(fw: Firmware, message: Message, _: int) -> Response:
    """Check and store the geometry (nothing stored on error).

    The ticks check is on the unsigned field, the store is int32 (12): ≥ 2³¹ is stored
    negative. The fixed firmware refuses it with 19.
    """
    assert isinstance(message, ConfigRobot)
    if not message.baseline > 0:
        return Response(result=Result.Error_MessageHandler_Config_NonPositiveBaseline)
    if not (message.wheel_circumference_left > 0 and message.wheel_circumference_right > 0):
        return Response(result=Result.Error_MessageHandler_Config_NonPositiveWheelCircumference)
    left = wrap_i32(message.ticks_per_revolution_left)
    right = wrap_i32(message.ticks_per_revolution_right)
    checked = (left, right) if fw.fixed else (
        message.ticks_per_revolution_left, message.ticks_per_revolution_right)
    if not (checked[0] > 0 and checked[1] > 0):
        return Response(result=Result.Error_MessageHandler_Config_NonPositiveTicksPerRevolution)
    fw.state.robot = dataclasses.replace(
        message, ticks_per_revolution_left=left, ticks_per_revolution_right=right
    )
    return Response()


def config_pid(fw: Firmware, message: Message, _: int) -> Response:
    """Store the three gain triples, unchecked."""
    assert isinstance(message, ConfigPid)
    for pid, gains in zip(fw.pids, (message.left, message.right, message.cross), strict=True):
        pid.gains = gains
    return Response()


def config_led(fw: Firmware, message: Message, _: int) -> Response:
    """Check the period and store the LED thresholds.

    Stock (7): the voltages are not checked here, only at the next ModeChange_Run. The fixed
    firmware refuses what the LED init would refuse, with `Error_InvalidArguments`.
    """
    assert isinstance(message, ConfigLed)
    if not message.update_period > 0:
        return Response(result=Result.Error_MessageHandler_Config_NonPositiveLEDUpdatePeriod)
    if fw.fixed and not (message.voltage_red > 0 and message.voltage_orange > 0
                         and message.voltage_hysteresis >= 0):
        return Response(result=Result.Error_InvalidArguments)
    fw.state.led = message
    return Response()


def set_velocity(fw: Firmware, message: Message, now_ms: int) -> Response:
    """Wheel setpoints from the body velocity and the configured baseline; answers a status."""
    assert isinstance(message, RunSetVelocity)
    half = F32(F32(fw.state.robot.baseline) * F32(message.angular) / F32(2.0))
    left, right = F32(message.linear) - half, F32(message.linear) + half
    fw.state.setpoints = (float(left), float(right))
    fw.state.cross_setpoint = float(left - right)
    return status(fw, message, now_ms)


def status(fw: Firmware, _: Message, now_ms: int) -> Response:
    """The status Response; tick and millisecond accumulators restart.

    The ticks are the control loop's sum plus each encoder's count since the last tick,
    read without clearing it (5): the next tick counts those again. The fixed firmware
    subtracts them from the next sum. `delta_millis` is float32 HAL ticks since the
    previous status, 0 at power-up (6).
    """
    s = fw.state
    left, right = fw.hw.encoders
    partial = (left.get_count(), right.get_count())
    ox, oy = fw.odometry.orientation
    v_left, v_right = s.speeds
    now = F32(now_ms)
    delta = int(now - F32(s.status.last_ms))
    response = Response(
        ticks_left=wrap_i32(s.status.ticks_left + partial[0]),
        ticks_right=wrap_i32(s.status.ticks_right + partial[1]),
        position_x=fw.odometry.x,
        position_y=fw.odometry.y,
        orientation_x=ox,
        orientation_y=oy,
        velocity_linear=float((F32(v_left) + F32(v_right)) / F32(2.0)),
        velocity_angular=s.angular_speed,
        delta_millis=delta % 2**16,
    )
    s.status = StatusAccumulator(last_ms=float(now))
    if fw.fixed:
        s.status.ticks_left, s.status.ticks_right = -partial[0], -partial[1]
    return response


def emergency_begin(fw: Firmware, _: Message, __: int) -> Response:
    """Enter Emergency (remembering the mode)."""
    fw.emergency_begin()
    return Response()


MODE_TABLE: dict[Mode, dict[MessageType, Handler]] = {
    Mode.CONFIG: {
        MessageType.ModeChange_Run: mode_run,
        MessageType.Config_Robot: config_robot,
        MessageType.Config_PID: config_pid,
        MessageType.Config_LED: config_led,
        MessageType.Emergency_Begin: emergency_begin,
    },
    Mode.RUN: {
        MessageType.Run_SetVelocity: set_velocity,
        MessageType.Run_GetStatus: status,
        MessageType.ModeChange_Config: mode_config,
        MessageType.Emergency_Begin: emergency_begin,
    },
}
"""Every transition in one place: (mode, type) → handler. Known types missing here answer
NotAvailable; types 0, 1 and ≥ 11 answer NotRecognized; in Emergency only Emergency_End works."""
