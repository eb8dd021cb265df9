"""`Emulator`: the whole board (firmware + FMW layer + physics), pure and driven by virtual time."""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass

from protocol import Result
from protocol.messages import Message

from .config import EmulatorConfig
from .firmware import Firmware
from .firmware_state import Mode
from .hardware import Hardware
from .physics import Pose, RobotBody

NS = 1_000_000_000
RECEIVED_MAXLEN = 10_000


@dataclass(frozen=True)
class ReceivedFrame:
    """One 41-byte window the board took in: when, the raw bytes, and what it decoded to."""

    time: float
    raw: bytes
    message: Message | None
    """None if the CRC failed or the type is unknown."""


class Emulator:
    """The board in virtual time: `feed` bytes in, `advance` the clock. Pure; NOT thread-safe."""

    def __init__(self, config: EmulatorConfig | None = None) -> None:
        self.config = config or EmulatorConfig()
        self.body = RobotBody(self.config)
        self.hardware = Hardware(self.body, self.config.watchdog_ms)
        self.firmware = Firmware(self.hardware)
        self.received: collections.deque[ReceivedFrame] = collections.deque(maxlen=RECEIVED_MAXLEN)
        self._ns = 0
        self._control_period_ns = round(NS / self.config.control_hz)
        self._watchdog_period_ns = round(NS / self.config.watchdog_check_hz)
        self._next_control_ns = self._control_period_ns
        self._next_watchdog_ns = self._watchdog_period_ns
        self._next_led_ns = self._led_period_ns()
        self._pending_output = bytearray()

    # --- the wire --------------------------------------------------------------------------

    def feed(self, data: bytes) -> bytes:
        """Host → board bytes (blind 41-byte windows); returns the board's answers at once."""
        out = bytearray()
        now_ms = self._now_ms
        for window in self.hardware.uart.receive(bytes(data)):
            frame, message = self.firmware.handle_window(window, now_ms)
            self.received.append(ReceivedFrame(self.now, window, message))
            out += frame
        return bytes(out)

    def advance(self, seconds: float) -> bytes:
        """Run timers and physics for seconds of virtual time; returns unsolicited output."""
        if not (math.isfinite(seconds) and seconds >= 0):
            raise ValueError(f"advance() needs a finite, non-negative duration, got {seconds!r}")
        end = self._ns + round(seconds * NS)
        while True:
            due = min(self._next_control_ns, self._next_watchdog_ns, self._next_led_ns)
            if due > end:
                break
            self._step_body_to(due)
            if due == self._next_control_ns:
                self._next_control_ns += self._control_period_ns
                if self.firmware.state.control_running:
                    self.firmware.control_tick(self._now_ms)
            if due == self._next_watchdog_ns:
                self._next_watchdog_ns += self._watchdog_period_ns
                self.firmware.watchdog_check(self._now_ms)
            if due == self._next_led_ns:
                self._next_led_ns = self._led_period_ns()
                self.firmware.led_tick()
        self._step_body_to(end)
        out = bytes(self._pending_output)
        self._pending_output.clear()
        return out

    def _step_body_to(self, ns: int) -> None:
        """Move the physics (not the firmware) forward to ns."""
        if ns > self._ns:
            self.body.step((ns - self._ns) / NS)
            self._ns = ns

    def _led_period_ns(self) -> int:
        """The next LED update, on the current update_period grid."""
        period = self.firmware.state.led.update_period * 1_000_000
        return (self._ns // period + 1) * period

    @property
    def _now_ms(self) -> int:
        """HAL_GetTick(): whole milliseconds since power-up."""
        return self._ns // 1_000_000

    # --- hardware events -------------------------------------------------------------------

    def press_user_button(self, long: bool = False) -> None:
        """Short press: enter Emergency; long (held ≥ 2 s, released): leave it."""
        if long:
            self.firmware.leave_emergency(self._now_ms)
        else:
            self.firmware.enter_emergency(self._now_ms)

    def press_motors_button(self) -> None:
        """The motors button: toggles the motor drivers on or off."""
        self.firmware.toggle_motors()

    def trigger_motor_fault(self) -> None:
        """Fault pin: motors and control loop stop; the unsolicited answer comes from advance()."""
        self._pending_output += self.firmware.fault_pin()

    def trigger_uart_error(self, result: Result = Result.Error_UART_Overrun) -> None:
        """A UART hardware error: motors stop, the receive restarts, a type-0 frame comes out."""
        if not Result.Error_UART_NegativeTimeout <= result <= Result.Error_UART_Overrun:
            raise ValueError(f"{result!r} is not a UART hardware error")
        self._pending_output += self.firmware.uart_error(Result(result))

    # --- what a test or the demo may look at -----------------------------------------------

    @property
    def now(self) -> float:
        """Virtual seconds since power-up."""
        return self._ns / NS

    @property
    def mode(self) -> Mode:
        """The firmware's mode (never sent over the wire)."""
        return self.firmware.state.mode

    @property
    def setpoints(self) -> tuple[float, float]:
        """The firmware's wheel setpoints (left, right), m/s."""
        return self.firmware.state.setpoints

    @property
    def duty(self) -> tuple[int, int]:
        """Signed PWM the motors apply right now (0 when stopped or disabled), ±3840."""
        return self.body.duty[0], self.body.duty[1]

    @property
    def wheel_speeds(self) -> tuple[float, float]:
        """The true wheel surface speeds (left, right), m/s."""
        return self.body.wheel_speed[0], self.body.wheel_speed[1]

    @property
    def odometry(self) -> Pose:
        """The firmware's float32 pose."""
        odo = self.firmware.odometry
        return Pose(odo.x, odo.y, odo.theta)

    @property
    def ground_truth(self) -> Pose:
        """The true body pose from the physics."""
        return self.body.pose

    @property
    def battery_voltage(self) -> float:
        """Battery terminal voltage (V); setting it sets the charge (for tests and demos)."""
        return self.body.volts

    @battery_voltage.setter
    def battery_voltage(self, volts: float) -> None:
        self.body.set_volts(volts)

    @property
    def led_state(self) -> str:
        """"off", "red", "orange" or "green"."""
        return self.hardware.led.state

    @property
    def pending_bytes(self) -> int:
        """Bytes received towards the current 41-byte window (nonzero means misaligned)."""
        return self.hardware.uart.pending
