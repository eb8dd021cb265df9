"""`Emulator`: the whole board (firmware + FMW layer + physics), pure and driven by virtual time."""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass

from protocol import FRAME_SIZE, Result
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
    """The board in virtual time: `feed` bytes in, `advance` the clock. Pure; NOT thread-safe.

    Bytes given to one `feed` arrive at the same instant, `now`. An answer occupies the
    line for one frame time (`config.baud`); bytes arriving meanwhile are held (one) or
    overrun (more), and the overrun's type-0 frame comes out when the answer is out, from
    whichever of `feed` or `advance` reaches that time. A host that waits for the whole
    answer (`line_free_at`) before sending never sees that.
    """

    def __init__(self, config: EmulatorConfig | None = None) -> None:
        self.config = config or EmulatorConfig()
        self.body = RobotBody(self.config)
        self.received: collections.deque[ReceivedFrame] = collections.deque(maxlen=RECEIVED_MAXLEN)
        self._ns = 0
        self._baud = self.config.baud
        self._control_period_ns = round(NS / self.config.control_hz)
        self._watchdog_period_ns = round(NS / self.config.watchdog_check_hz)
        self._power_up()

    def _power_up(self) -> None:
        """Firmware state, peripherals and timers as at reset, at the current virtual time."""
        fixed = self.config.firmware == "fixed"
        self.body.duty[:] = [0, 0]
        self.hardware = Hardware(self.body, self.config.watchdog_ms, self._baud,
                                 edges_per_line=(4, 4) if fixed else (2, 4))
        self.firmware = Firmware(self.hardware, fixed=fixed)
        self._boot_ns = self._ns
        self._next_control_ns = self._ns + self._control_period_ns
        self._next_watchdog_ns = self._ns + self._watchdog_period_ns
        self._next_led_ns = self._led_period_ns()
        self._pending_output = bytearray()
        self._button_release_ns: int | None = None

    def power_cycle(self) -> None:
        """Reset the board: Config, power-up defaults, pose zero, HAL tick from 0.

        The physical robot stays where it is (its wheels coast to a stop); virtual time
        (`now`) runs on, `uptime` restarts.
        """
        self._power_up()

    def set_line(self, baud: int | None) -> None:
        """The line rate the board's answers take (a transport sets its own pacing here)."""
        self._baud = baud
        self.hardware.uart.set_baud(baud)

    # --- the wire --------------------------------------------------------------------------

    def feed(self, data: bytes) -> bytes:
        """Host → board bytes arriving now (blind 41-byte windows); returns what the board sent."""
        out = bytearray(self._rearm_uart(self._ns))
        uart = self.hardware.uart
        view, i = bytes(data), 0
        while i < len(view):
            if uart.busy(self._ns):
                uart.hold(view[i:])
                break
            chunk = view[i : i + FRAME_SIZE - uart.pending]
            i += len(chunk)
            window = uart.receive(chunk)
            if window is not None:
                frame, message = self.firmware.handle_window(window, self._now_ms, self._ns)
                self.received.append(ReceivedFrame(self.now, window, message))
                out += frame
                out += self._rearm_uart(self._ns)
        return bytes(out)

    def settle(self) -> bytes:
        """Advance until the board's answers are fully out (as a host waiting for them would);
        returns what it sent meanwhile (e.g. an overrun's type-0 frame)."""
        out = bytearray()
        while self.line_free_at > self.now:
            out += self.advance(self.line_free_at - self.now)
        return bytes(out)

    def _rearm_uart(self, ns: int) -> bytes:
        """Once the answer is out: re-arm the receive, or report the overrun (type 0)."""
        out = bytearray()
        uart = self.hardware.uart
        while uart.transmitting and uart.busy_until_ns <= ns:
            at = uart.busy_until_ns
            if uart.rearm():
                out += self.firmware.uart_error(Result.Error_UART_Overrun, at)
        return bytes(out)

    def advance(self, seconds: float) -> bytes:
        """Run timers and physics for seconds of virtual time; returns unsolicited output."""
        if not (math.isfinite(seconds) and seconds >= 0):
            raise ValueError(f"advance() needs a finite, non-negative duration, got {seconds!r}")
        end = self._ns + round(seconds * NS)
        uart = self.hardware.uart
        out = self._pending_output
        while True:
            rearm = uart.busy_until_ns if uart.transmitting else end + 1
            release = end + 1 if self._button_release_ns is None else self._button_release_ns
            due = min(self._next_control_ns, self._next_watchdog_ns, self._next_led_ns, rearm,
                      release)
            if due > end:
                break
            self._step_body_to(due)
            if due == rearm:
                out += self._rearm_uart(due)
            if due == release:
                self._button_release_ns = None
                self.firmware.user_button(False, self._now_ms)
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
        result = bytes(out)
        out.clear()
        return result

    def _step_body_to(self, ns: int) -> None:
        """Move the physics (not the firmware) forward to ns."""
        if ns > self._ns:
            self.body.step((ns - self._ns) / NS)
            self._ns = ns

    def _led_period_ns(self) -> int:
        """The next LED update, on the current update_period grid since reset."""
        period = self.firmware.state.led.update_period * 1_000_000
        return self._boot_ns + ((self._ns - self._boot_ns) // period + 1) * period

    @property
    def _now_ms(self) -> int:
        """HAL_GetTick(): whole milliseconds since the last reset."""
        return (self._ns - self._boot_ns) // 1_000_000

    # --- hardware events -------------------------------------------------------------------

    def press_user_button(self, long: bool = False, held: float | None = None) -> None:
        """Press the user button now and release it `held` s later in virtual time (default
        0.3 s, long 2.05 s); what it does happens at the release, inside `advance`.

        Held 0.2–2 s: Emergency; ≥ 2 s: emergency-end (on the stock firmware in any mode:
        from Run after ModeChange_Run that is Config, driving on); ≤ 0.2 s: ignored.
        """
        held = (2.05 if long else 0.3) if held is None else held
        if not (math.isfinite(held) and held >= 0):
            raise ValueError(f"held must be a finite, non-negative duration, got {held!r}")
        if self._button_release_ns is not None:
            raise ValueError("the user button is still held from the previous press")
        self.firmware.user_button(True, self._now_ms)
        self._button_release_ns = self._ns + round(held * NS)

    def press_motors_button(self) -> None:
        """The motors button: toggles the motor drivers on or off."""
        self.firmware.toggle_motors()

    def trigger_motor_fault(self) -> None:
        """Fault pin. Stock firmware: nothing happens (firmware.md item 9). Fixed: motors and
        control loop stop; the unsolicited answer comes from advance()."""
        self._pending_output += self.firmware.fault_pin(self._ns)

    def trigger_uart_error(self, result: Result = Result.Error_UART_Overrun) -> None:
        """A UART hardware error: motors stop, the receive restarts, a type-0 frame comes out."""
        if not Result.Error_UART_NegativeTimeout <= result <= Result.Error_UART_Overrun:
            raise ValueError(f"{result!r} is not a UART hardware error")
        self._pending_output += self.firmware.uart_error(Result(result), self._ns)

    # --- what a test or the demo may look at -----------------------------------------------

    @property
    def now(self) -> float:
        """Virtual seconds since the emulator was made (a power cycle does not reset it)."""
        return self._ns / NS

    @property
    def uptime(self) -> float:
        """Virtual seconds since the board's last reset."""
        return (self._ns - self._boot_ns) / NS

    @property
    def line_free_at(self) -> float:
        """Virtual time at which the board's last answer is fully out (≤ now when idle)."""
        uart = self.hardware.uart
        return uart.busy_until_ns / NS if uart.transmitting else self.now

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
