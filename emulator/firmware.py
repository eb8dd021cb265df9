"""The application on top of the FMW layer: dispatch, peripherals' init, emergency, the ISRs.

`Firmware(hardware, fixed=False)` is upstream 1d7d1ae as it runs; `fixed=True` fixes the
bugs firmware.md lists under "What the code really does": Run → Config works (1), status
ticks are not repeated (5), the pose reads identity before the first tick (8), the fault
pin interrupt works (9), bad LED voltages (7) and ticks ≥ 2³¹ (12) are refused at Config,
the long button press only leaves Emergency (13), and both encoders count ×4 (14). The line
discipline (2), the timer rates (3, 4), the first `delta_millis` from reset (6), what feeds
the watchdog (11), the UART error's one-tick stop (10), the stall while answering (16) and
the buttons' debounce (17) stay. Item numbers: docs/firmware.md.
"""

from __future__ import annotations

import numpy as np

from protocol import (
    BODY_SIZE,
    CRC_SKIP,
    ConfigRobot,
    MessageType,
    Response,
    Result,
    crc_field,
    decode_body,
    frame_crc,
)
from protocol.messages import Message

from .control import F32, Odometry, Pid, to_pwm
from .firmware_state import DEFAULT_GAINS, FirmwareState, Mode
from .hardware import Hardware
from .message_handler import MODE_TABLE, led_config_valid

DEBOUNCE_MS = 200
"""User button edges within this of the last accepted edge are ignored."""
HOLD_MS = 2000
"""A press held this long calls emergency-end instead of emergency-begin."""
U32 = 2**32


class Firmware:
    """`message_handler` and the interrupts (control loop, watchdog, buttons) over one Hardware."""

    def __init__(self, hardware: Hardware, fixed: bool = False) -> None:
        self.hw = hardware
        self.fixed = fixed
        self.state = FirmwareState()
        self.pids = (Pid(DEFAULT_GAINS), Pid(DEFAULT_GAINS), Pid(DEFAULT_GAINS))
        self.odometry = Odometry(identity_at_power_up=fixed)
        self._robot_f32: tuple[ConfigRobot | None, tuple[np.float32, ...]] = (None, ())

    # --- the message handler -------------------------------------------------------------

    def handle_window(
        self, window: bytes, now_ms: int, now_ns: int
    ) -> tuple[bytes, Message | None]:
        """Answer one 41-byte window: CRC first, then the mode table; returns (frame, decoded)."""
        self.hw.watchdog.kick(now_ms)
        if crc_field(window) != CRC_SKIP and crc_field(window) != frame_crc(window):
            return self.reply(Response(result=Result.Error_UART_Crc), now_ns), None
        message: Message | None = None
        try:
            kind = MessageType(window[0])
            message = decode_body(kind, window[5 : 5 + BODY_SIZE])
        except ValueError:
            kind = None
        if self.state.mode is Mode.EMERGENCY:
            result = Result.Error_Command_NotAvailable
            if kind is MessageType.Emergency_End and message is not None:
                self.emergency_end()
                result = Result.Ok
            return self.reply(Response(result=result), now_ns), message
        if kind is None or message is None or kind in (MessageType.None_, MessageType.Response):
            return self.reply(Response(result=Result.Error_Command_NotRecognized), now_ns), message
        handler = MODE_TABLE[self.state.mode].get(kind)
        if handler is None:
            return self.reply(Response(result=Result.Error_Command_NotAvailable), now_ns), message
        return self.reply(handler(self, message, now_ms), now_ns), message

    def reply(self, response: Response, now_ns: int) -> bytes:
        """Send an answer with a real CRC (blocking: the line is busy for one frame time)."""
        return self.hw.uart.transmit(response, now_ns)

    def transition(self, mode: Mode) -> None:
        """`fmw_mode_transition`: the previous mode is remembered."""
        self.state.previous_mode = self.state.mode
        self.state.mode = mode

    # --- peripherals, as the FMW layer starts them ---------------------------------------

    def encoders_init(self, now_ms: int) -> Result:
        """Start both encoders, counts zeroed; `Error_Hal` if they run already."""
        self.state.last_tick_ms = 0
        for encoder in self.hw.encoders:
            if not encoder.start():
                return Result.Error_Hal
            encoder.reset()
        self.state.last_tick_ms = now_ms
        return Result.Ok

    def motors_init(self, _: int = 0) -> Result:
        """Start both PWM channels, stopped; `Error_Hal` if one runs already."""
        for motor in self.hw.motors:
            if not motor.enable():
                return Result.Error_Hal
        for motor in self.hw.motors:
            motor.stop()
        return Result.Ok

    def led_init(self, _: int = 0) -> Result:
        """Check the LED voltages (`Error_InvalidArguments`), start its PWM (`Error_Hal`)."""
        if not led_config_valid(self.state.led):
            return Result.Error_InvalidArguments
        return Result.Ok if self.hw.led.start() else Result.Error_Hal

    # --- emergency -------------------------------------------------------------------------

    def emergency_begin(self) -> None:
        """Motors stopped and disabled if running, the mode remembered, encoder counts reset."""
        s = self.state
        if s.mode is Mode.EMERGENCY:
            return
        s.motors_were_running = self.hw.motors[0].enabled
        if s.motors_were_running:
            for motor in self.hw.motors:
                motor.disable()
        s.previous_mode = s.mode
        s.mode = Mode.EMERGENCY
        for encoder in self.hw.encoders:
            encoder.reset()

    def emergency_end(self) -> None:
        """Back to the remembered mode (if any), motors restarted if they ran before."""
        s = self.state
        if s.previous_mode is None:
            return
        s.mode, s.previous_mode = s.previous_mode, None
        if s.motors_were_running:
            self.motors_init()

    # --- buttons and pins ------------------------------------------------------------------

    def user_button(self, pressed: bool, now_ms: int) -> None:
        """One edge of the user button (EXTI on both edges, 200 ms debounce on either).

        Released after < 2 s: emergency-begin; after ≥ 2 s: emergency-end, in any mode on
        the stock firmware (13), only in Emergency on the fixed one.
        """
        s = self.state
        if (now_ms - s.button_last_edge_ms) % U32 <= DEBOUNCE_MS:
            return
        s.button_last_edge_ms = now_ms
        if pressed:
            s.button_pressed_ms = now_ms
            return
        if (now_ms - s.button_pressed_ms) % U32 < HOLD_MS:
            self.emergency_begin()
        elif s.mode is Mode.EMERGENCY or not self.fixed:
            self.emergency_end()

    def motors_button(self, now_ms: int) -> None:
        """The motors button's press (EXTI on its falling edge only): toggles the motors,
        unless within 200 ms of the last press taken (`> FMW_DEBOUNCE_DELAY`)."""
        s = self.state
        if (now_ms - s.motors_button_last_ms) % U32 <= DEBOUNCE_MS:
            return
        s.motors_button_last_ms = now_ms
        self.toggle_motors()

    def toggle_motors(self) -> None:
        """The motors button, in any mode: both running → stop them, else start them."""
        if all(motor.enabled for motor in self.hw.motors):
            for motor in self.hw.motors:
                motor.disable()
        else:
            self.motors_init()

    def fault_pin(self, now_ns: int) -> bytes:
        """Motor driver fault. Stock (9): the pins have no interrupt, nothing happens. Fixed:
        motors and control loop stop and an unsolicited `Error_FaultPinTriggered` goes out."""
        if not self.fixed:
            return b""
        for motor in self.hw.motors:
            motor.stop()
        self.state.control_running = False
        return self.reply(Response(result=Result.Error_FaultPinTriggered), now_ns)

    def uart_error(self, result: Result, now_ns: int) -> bytes:
        """A UART error: motors stopped until the next control tick (10), receive aborted,
        a type-0 frame carrying the error."""
        for motor in self.hw.motors:
            motor.stop()
        self.hw.uart.abort_receive()
        return self.reply(Response(result=result, type=MessageType.None_), now_ns)

    # --- timers ----------------------------------------------------------------------------

    def _robot_constants(self) -> tuple[np.float32, ...]:
        """The geometry as float32, converted once per Config_Robot."""
        robot = self.state.robot
        if self._robot_f32[0] is not robot:
            self._robot_f32 = (robot, (
                F32(robot.wheel_circumference_left), F32(robot.ticks_per_revolution_left),
                F32(robot.wheel_circumference_right), F32(robot.ticks_per_revolution_right),
                F32(robot.baseline)))
        return self._robot_f32[1]

    def control_tick(self, now_ms: int) -> None:
        """TIM6: encoders, odometry, wheel speeds (per whole elapsed ms), three PIDs, PWM."""
        s = self.state
        left, right = self.hw.encoders
        ticks_left = left.get_count()
        left.reset()
        ticks_right = right.get_count()
        right.reset()
        s.status.ticks_left += ticks_left
        s.status.ticks_right += ticks_right
        circ_left, tpr_left, circ_right, tpr_right, baseline = self._robot_constants()
        d_left = F32(ticks_left) * circ_left / tpr_left
        d_right = F32(ticks_right) * circ_right / tpr_right
        self.odometry.update(d_left, d_right, baseline)
        elapsed_ms = (now_ms - s.last_tick_ms) % U32
        s.last_tick_ms = now_ms
        if elapsed_ms:
            seconds = F32(elapsed_ms) / F32(1000.0)
            v_left, v_right = float(d_left / seconds), float(d_right / seconds)
        else:
            v_left = v_right = 0.0
        s.speeds = (v_left, v_right)
        s.angular_speed = float((F32(v_right) - F32(v_left)) / baseline)
        set_left, set_right = s.setpoints
        pid_left, pid_right, pid_cross = self.pids
        cross = pid_cross.update(s.cross_setpoint - (v_left - v_right))
        self.hw.motors[0].set_speed(to_pwm(pid_left.update(set_left - v_left) + cross))
        self.hw.motors[1].set_speed(to_pwm(pid_right.update(set_right - v_right) - cross))

    def watchdog_check(self, now_ms: int) -> None:
        """TIM7: in Run, more than the grace period without a window means Emergency."""
        if self.state.mode is Mode.RUN and self.hw.watchdog.expired(now_ms):
            self.emergency_begin()

    def led_tick(self) -> None:
        """Every update_period ms in Run: move the battery LED (dark while its PWM is off)."""
        if self.state.mode is Mode.RUN:
            led = self.state.led
            volts = self.hw.battery.read_volts()
            self.hw.led.update(volts, led.voltage_red, led.voltage_orange, led.voltage_hysteresis)
