"""The application on top of the FMW layer: modes, the message handler table, the control loop."""

from __future__ import annotations

from collections.abc import Callable

from protocol import (
    BODY_SIZE,
    CRC_SKIP,
    ConfigLed,
    ConfigPid,
    ConfigRobot,
    MessageType,
    Response,
    Result,
    RunSetVelocity,
    crc_field,
    decode_body,
    frame_crc,
)
from protocol.messages import Message

from .control import F32, Odometry, Pid, to_pwm
from .firmware_state import DEFAULT_GAINS, FirmwareState, Mode, StatusAccumulator
from .hardware import Hardware

Handler = Callable[["Firmware", Message, int], Response]


def _wrap_i32(value: int) -> int:
    """Two's-complement wrap to int32 (the accumulators are int32_t)."""
    return (value + 2**31) % 2**32 - 2**31


class Firmware:
    """`fmw_message_handler` plus the control-loop ISR, over one Hardware instance."""

    def __init__(self, hardware: Hardware) -> None:
        self.hw = hardware
        self.state = FirmwareState()
        self.pids = (Pid(DEFAULT_GAINS), Pid(DEFAULT_GAINS), Pid(DEFAULT_GAINS))
        self.odometry = Odometry()

    # --- the message handler -------------------------------------------------------------

    def handle_window(self, window: bytes, now_ms: int) -> tuple[bytes, Message | None]:
        """Answer one 41-byte window: CRC first, then the mode table; returns (frame, decoded)."""
        self.hw.watchdog.kick(now_ms)
        if crc_field(window) != CRC_SKIP and crc_field(window) != frame_crc(window):
            return self._reply(Response(result=Result.Error_UART_Crc)), None
        message: Message | None = None
        try:
            kind = MessageType(window[0])
            message = decode_body(kind, window[5 : 5 + BODY_SIZE])
        except ValueError:
            kind = None
        if self.state.mode is Mode.EMERGENCY:
            if kind is MessageType.Emergency_End and message is not None:
                return self._reply(self._emergency_end(message, now_ms)), message
            return self._reply(Response(result=Result.Error_Command_NotAvailable)), message
        if kind is None or message is None or kind in (MessageType.None_, MessageType.Response):
            return self._reply(Response(result=Result.Error_Command_NotRecognized)), message
        handler = MODE_TABLE[self.state.mode].get(kind)
        if handler is None:
            return self._reply(Response(result=Result.Error_Command_NotAvailable)), message
        return self._reply(handler(self, message, now_ms)), message

    def _reply(self, response: Response) -> bytes:
        """Encode an answer with a real CRC."""
        return self.hw.uart.transmit(response)

    def _mode_run(self, _: Message, now_ms: int) -> Response:
        """Config → Run: encoders (reset), motors (stopped), LED, control loop."""
        for encoder in self.hw.encoders:
            encoder.start()
        for motor in self.hw.motors:
            motor.enable()
        for pid in self.pids:
            pid.reset()
        self.hw.led.start()
        s = self.state
        s.status = StatusAccumulator(last_ms=now_ms)
        s.last_tick_ms = now_ms
        s.speeds = (0.0, 0.0)
        s.control_running = True
        s.mode = Mode.RUN
        return Response()

    def _mode_config(self, _: Message, now_ms: int) -> Response:
        """Run → Config: everything stops; the setpoints stay."""
        for motor in self.hw.motors:
            motor.disable()
        for encoder in self.hw.encoders:
            encoder.reset()
            encoder.stop()
        self.hw.led.stop()
        self.state.control_running = False
        self.state.mode = Mode.CONFIG
        return Response()

    def _config_robot(self, message: Message, _: int) -> Response:
        """Check and store the geometry (nothing stored on error)."""
        assert isinstance(message, ConfigRobot)
        if not message.baseline > 0:
            return Response(result=Result.Error_MessageHandler_Config_NonPositiveBaseline)
        if not (message.wheel_circumference_left > 0 and message.wheel_circumference_right > 0):
            return Response(result=Result.Error_MessageHandler_Config_NonPositiveWheelCircumference)
        if not (message.ticks_per_revolution_left > 0 and message.ticks_per_revolution_right > 0):
            return Response(result=Result.Error_MessageHandler_Config_NonPositiveTicksPerRevolution)
        self.state.robot = message
        return Response()

    def _config_pid(self, message: Message, _: int) -> Response:
        """Store the three gain triples, unchecked."""
        assert isinstance(message, ConfigPid)
        for pid, gains in zip(self.pids, (message.left, message.right, message.cross), strict=True):
            pid.gains = gains
        return Response()

    def _config_led(self, message: Message, _: int) -> Response:
        """Check the period and store the LED thresholds."""
        assert isinstance(message, ConfigLed)
        if not message.update_period > 0:
            return Response(result=Result.Error_MessageHandler_Config_NonPositiveLEDUpdatePeriod)
        self.state.led = message
        return Response()

    def _set_velocity(self, message: Message, now_ms: int) -> Response:
        """Wheel setpoints from the body velocity and the configured baseline; answers a status."""
        assert isinstance(message, RunSetVelocity)
        half = F32(F32(self.state.robot.baseline) * F32(message.angular) / F32(2.0))
        left, right = F32(message.linear) - half, F32(message.linear) + half
        self.state.setpoints = (float(left), float(right))
        self.state.cross_setpoint = float(left - right)
        return self._status(message, now_ms)

    def _status(self, _: Message, now_ms: int) -> Response:
        """The status Response; its tick and millisecond accumulators restart."""
        s = self.state
        ox, oy = self.odometry.orientation
        v_left, v_right = s.speeds
        baseline = F32(s.robot.baseline)
        response = Response(
            ticks_left=_wrap_i32(s.status.ticks_left),
            ticks_right=_wrap_i32(s.status.ticks_right),
            position_x=self.odometry.x,
            position_y=self.odometry.y,
            orientation_x=ox,
            orientation_y=oy,
            velocity_linear=float((F32(v_left) + F32(v_right)) / F32(2.0)),
            velocity_angular=float((F32(v_right) - F32(v_left)) / baseline),
            delta_millis=(now_ms - s.status.last_ms) & 0xFFFF,
        )
        s.status = StatusAccumulator(last_ms=now_ms)
        return response

    def _emergency_begin(self, _: Message | None, now_ms: int) -> Response:
        """Enter Emergency: motors stopped and disabled, encoders reset, mode remembered."""
        s = self.state
        if s.mode is Mode.EMERGENCY:
            return Response()
        s.motors_were_running = any(motor.enabled for motor in self.hw.motors)
        if s.motors_were_running:
            for motor in self.hw.motors:
                motor.disable()
            for encoder in self.hw.encoders:
                encoder.reset()
        s.previous_mode = s.mode
        s.mode = Mode.EMERGENCY
        return Response()

    def _emergency_end(self, _: Message | None, now_ms: int) -> Response:
        """Back to the remembered mode; motors restarted if they ran before."""
        s = self.state
        if s.mode is not Mode.EMERGENCY:
            return Response(result=Result.Error_Command_NotAvailable)
        if s.motors_were_running:
            for motor in self.hw.motors:
                motor.enable()
        s.mode = s.previous_mode
        return Response()

    # --- hardware events ---------------------------------------------------------------

    def enter_emergency(self, now_ms: int) -> None:
        """User button (short press) or watchdog: as Emergency_Begin."""
        self._emergency_begin(None, now_ms)

    def leave_emergency(self, now_ms: int) -> None:
        """User button held ≥ 2 s: as Emergency_End."""
        self._emergency_end(None, now_ms)

    def toggle_motors(self) -> None:
        """The motors button: switch the motor drivers on or off (Run mode only)."""
        if self.state.mode is not Mode.RUN:
            return
        for motor in self.hw.motors:
            if motor.enabled:
                motor.disable()
            else:
                motor.enable()

    def fault_pin(self) -> bytes:
        """Motor driver fault: stop the motors and the control loop; the unsolicited answer."""
        for motor in self.hw.motors:
            motor.stop()
        self.state.control_running = False
        return self._reply(Response(result=Result.Error_FaultPinTriggered))

    def uart_error(self, result: Result) -> bytes:
        """A UART hardware error: stop the motors, abort the receive, answer a type-0 frame."""
        for motor in self.hw.motors:
            motor.stop()
        self.hw.uart.abort_receive()
        return self._reply(Response(result=result, type=MessageType.None_))

    # --- timers --------------------------------------------------------------------------

    def control_tick(self, now_ms: int) -> None:
        """One control-loop interrupt: encoders, odometry, wheel speeds, three PIDs, PWM."""
        s = self.state
        robot = s.robot
        ticks = [encoder.get_count() for encoder in self.hw.encoders]
        for encoder in self.hw.encoders:
            encoder.reset()
        s.status.ticks_left += ticks[0]
        s.status.ticks_right += ticks[1]
        d_left = F32(ticks[0]) * F32(robot.wheel_circumference_left) / F32(
            robot.ticks_per_revolution_left
        )
        d_right = F32(ticks[1]) * F32(robot.wheel_circumference_right) / F32(
            robot.ticks_per_revolution_right
        )
        self.odometry.update(d_left, d_right, F32(robot.baseline))
        elapsed_ms = now_ms - s.last_tick_ms
        s.last_tick_ms = now_ms
        if elapsed_ms > 0:
            seconds = F32(elapsed_ms) / F32(1000.0)
            s.speeds = (float(d_left / seconds), float(d_right / seconds))
        else:
            s.speeds = (0.0, 0.0)
        v_left, v_right = s.speeds
        set_left, set_right = s.setpoints
        pid_left, pid_right, pid_cross = self.pids
        cross = pid_cross.update(s.cross_setpoint - (v_left - v_right))
        duty_left = to_pwm(pid_left.update(set_left - v_left) + cross)
        duty_right = to_pwm(pid_right.update(set_right - v_right) - cross)
        self.hw.motors[0].set_speed(duty_left)
        self.hw.motors[1].set_speed(duty_right)

    def watchdog_check(self, now_ms: int) -> None:
        """The 1 Hz timer: in Run, too long without a frame means Emergency."""
        if self.state.mode is Mode.RUN and self.hw.watchdog.expired(now_ms):
            self._emergency_begin(None, now_ms)

    def led_tick(self) -> None:
        """Every update_period ms in Run: move the battery LED."""
        if self.state.mode is Mode.RUN:
            led = self.state.led
            volts = self.hw.battery.read_volts()
            self.hw.led.update(volts, led.voltage_red, led.voltage_orange, led.voltage_hysteresis)


MODE_TABLE: dict[Mode, dict[MessageType, Handler]] = {
    Mode.CONFIG: {
        MessageType.ModeChange_Run: Firmware._mode_run,
        MessageType.Config_Robot: Firmware._config_robot,
        MessageType.Config_PID: Firmware._config_pid,
        MessageType.Config_LED: Firmware._config_led,
        MessageType.Emergency_Begin: Firmware._emergency_begin,
    },
    Mode.RUN: {
        MessageType.Run_SetVelocity: Firmware._set_velocity,
        MessageType.Run_GetStatus: Firmware._status,
        MessageType.ModeChange_Config: Firmware._mode_config,
        MessageType.Emergency_Begin: Firmware._emergency_begin,
    },
}
"""Every transition in one place: (mode, type) → handler. Known types missing here answer
NotAvailable; types 0, 1 and ≥ 11 answer NotRecognized; in Emergency only Emergency_End works."""

