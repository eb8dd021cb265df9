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
MS = 1_000_000
RECEIVED_MAXLEN = 10_000
SHORT_PRESS_MS = 300
"""`press_user_button()`: held this long on the board's HAL clock (past the 200 ms debounce)."""
LONG_PRESS_MS = 2050
"""`press_user_button(long=True)`: held this long on the HAL clock (the firmware wants 2000)."""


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
    line for one frame time (`config.baud`) after a short handler latency; bytes arriving
    meanwhile are held (one) or overrun (more), and the overrun's type-0 frame comes out
    when the answer is out, from whichever of `feed` or `advance` reaches that time. A host
    that waits for the whole answer (`line_free_at`) before sending never sees that.

    While it answers the CPU is inside a priority-0 interrupt that nothing preempts: the
    control loop's timer updates due meanwhile merge into one tick at the end, the watchdog
    check, button edges and the LED wait for the end, and the HAL millisecond clock loses
    the ticks it missed but one (`hal_ms`).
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
        self._release_ns: int | None = None
        """When a scheduled user-button release is due (virtual ns)."""
        self._release_hal_ms: int | None = None
        """...and the HAL ms it must have reached (a press measured on the board's clock)."""
        self.user_pressed = False
        """The user button's pin: pressed now."""
        self.motors_pressed = False
        """The motors button: pressed now (only its press edge has an interrupt)."""
        self._held_exti: list[str] = []
        """EXTI lines pending while the CPU answers: "user", "motors", "fault" (one each)."""
        self._held_timers: set[str] = set()
        """Timer updates pending meanwhile: "control", "watchdog", "led" (merged)."""
        self._held_uart_errors: list[Result] = []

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
        out = bytearray(self._answer_out(self._ns))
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
                out += self._answer_out(self._ns)
        return bytes(out)

    def settle(self) -> bytes:
        """Advance until the board's answers are fully out (as a host waiting for them would);
        returns what it sent meanwhile (e.g. an overrun's type-0 frame)."""
        out = bytearray()
        while self.line_free_at > self.now:
            out += self.advance(self.line_free_at - self.now)
        return bytes(out)

    def _answer_out(self, ns: int) -> bytes:
        """Answers fully out by ns: re-arm the receive, or report the overrun (type 0, sent
        from the error interrupt: the CPU stays busy); once it is free, run what waited."""
        out = bytearray()
        uart = self.hardware.uart
        while uart.transmitting and uart.busy_until_ns <= ns:
            at = uart.busy_until_ns
            self.hardware.systick.stall(uart.busy_since_ns - self._boot_ns, at - self._boot_ns)
            if uart.rearm():
                out += self.firmware.uart_error(Result.Error_UART_Overrun, at)
            elif self._held_uart_errors:
                out += self.firmware.uart_error(self._held_uart_errors.pop(0), at)
            if not uart.transmitting:
                self._run_held()
        return bytes(out)

    def _run_held(self) -> None:
        """The interrupts that came due while the CPU answered, in the NVIC's order (same
        priority: lowest IRQ number first: EXTI, TIM6, TIM7), then the main loop's LED."""
        now_ms = self._now_ms
        for line in self._held_exti:
            self._exti(line, now_ms)
        self._held_exti.clear()
        held, self._held_timers = self._held_timers, set()
        if "control" in held and self.firmware.state.control_running:
            self.firmware.control_tick(now_ms)
        if "watchdog" in held:
            self.firmware.watchdog_check(now_ms)
        if "led" in held:
            self.firmware.led_tick()

    def _exti(self, line: str, now_ms: int) -> None:
        """One EXTI callback; the user button's reads the pin as it is when it runs."""
        if line == "user":
            self.firmware.user_button(self.user_pressed, now_ms)
        elif line == "motors":
            self.firmware.motors_button(now_ms)
        else:
            self._pending_output += self.firmware.fault_pin(self._ns)

    def _edge(self, line: str) -> None:
        """An EXTI edge now: its callback runs at once, or when the CPU leaves the answer
        (a second edge on a line already pending adds nothing)."""
        self._pending_output += self._answer_out(self._ns)
        if self.hardware.uart.transmitting:
            if line not in self._held_exti:
                self._held_exti.append(line)
        else:
            self._exti(line, self._now_ms)

    def _timer(self, name: str) -> bool:
        """A timer update now: True to run its handler, False if the CPU is answering (held,
        merged with any other update of that timer meanwhile)."""
        if self.hardware.uart.transmitting:
            self._held_timers.add(name)
            return False
        return True

    def advance(self, seconds: float) -> bytes:
        """Run timers and physics for seconds of virtual time; returns unsolicited output."""
        if not (math.isfinite(seconds) and seconds >= 0):
            raise ValueError(f"advance() needs a finite, non-negative duration, got {seconds!r}")
        end = self._ns + round(seconds * NS)
        uart = self.hardware.uart
        out = self._pending_output
        never = end + 1
        while True:
            rearm = uart.busy_until_ns if uart.transmitting else never
            release = never if self._release_ns is None else self._release_ns
            due = min(self._next_control_ns, self._next_watchdog_ns, self._next_led_ns, rearm,
                      release)
            if due > end:
                break
            self._step_body_to(due)
            if due == rearm:
                out += self._answer_out(due)
                continue  # what else is due now runs with the CPU free (or held again)
            if due == release:
                self._release_due()
            if due == self._next_control_ns:
                self._next_control_ns += self._control_period_ns
                if self._timer("control") and self.firmware.state.control_running:
                    self.firmware.control_tick(self._now_ms)
            if due == self._next_watchdog_ns:
                self._next_watchdog_ns += self._watchdog_period_ns
                if self._timer("watchdog"):
                    self.firmware.watchdog_check(self._now_ms)
            if due == self._next_led_ns:
                self._next_led_ns = self._led_period_ns()
                if self._timer("led"):
                    self.firmware.led_tick()
        self._step_body_to(end)
        result = bytes(out)
        out.clear()
        return result

    def _release_due(self) -> None:
        """A scheduled release: now, or later if the HAL clock has not counted the press yet."""
        target = self._release_hal_ms
        if target is not None and self._now_ms < target:
            self._release_ns = self._ns + (target - self._now_ms) * MS
            return
        self._release_ns = self._release_hal_ms = None
        self.set_user_button(False)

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
        """HAL_GetTick(): the milliseconds SysTick has counted since the last reset."""
        return self.hardware.systick.ms(self._ns - self._boot_ns)

    # --- hardware events -------------------------------------------------------------------

    def set_user_button(self, pressed: bool) -> None:
        """The user button's pin goes down (pressed) or up now; both edges interrupt.

        The firmware ignores an edge within 200 ms of the last one it took (so a press
        released within 200 ms does nothing); a release after less than 2 s is emergency-
        begin, after 2 s or more emergency-end (stock firmware: in any mode). Both times
        are the board's HAL milliseconds, which run slow while it answers (`hal_ms`).
        """
        if pressed == self.user_pressed:
            raise ValueError(f"the user button is already {'down' if pressed else 'up'}")
        if not pressed:
            self._release_ns = self._release_hal_ms = None
        self.user_pressed = pressed
        self._edge("user")

    def press_user_button(self, long: bool = False, held: float | None = None) -> None:
        """Press the user button now and release it later, inside `advance`: after `held` s
        of virtual time, or by default once the board's HAL clock has counted 300 ms (a short
        press: Emergency) or, long, 2050 ms (emergency-end; stock firmware in any mode: from
        Run after ModeChange_Run that is Config, driving on). Held ≤ 0.2 s: ignored.
        """
        if held is not None and not (math.isfinite(held) and held >= 0):
            raise ValueError(f"held must be a finite, non-negative duration, got {held!r}")
        if self.user_pressed:
            raise ValueError("the user button is still held from the previous press")
        self.set_user_button(True)
        if held is None:
            wait_ms = LONG_PRESS_MS if long else SHORT_PRESS_MS
            self._release_hal_ms = self._now_ms + wait_ms
            self._release_ns = self._ns + wait_ms * MS
        else:
            self._release_ns = self._ns + round(held * NS)

    def set_motors_button(self, pressed: bool) -> None:
        """The motors button goes down or up now. Only the press (its falling edge) has an
        interrupt: it toggles the motor drivers, in any mode, unless within 200 ms of the
        last press the firmware took."""
        if pressed == self.motors_pressed:
            raise ValueError(f"the motors button is already {'down' if pressed else 'up'}")
        self.motors_pressed = pressed
        if pressed:
            self._edge("motors")

    def press_motors_button(self) -> None:
        """Press and release the motors button: toggles the motor drivers on or off."""
        self.set_motors_button(True)
        self.set_motors_button(False)

    def trigger_motor_fault(self) -> None:
        """Fault pin. Stock firmware: nothing happens, no interrupt is configured for it
        (firmware.md item 9). Fixed: motors and control loop stop; the unsolicited answer
        comes from advance()."""
        if self.config.firmware == "fixed":
            self._edge("fault")

    def trigger_uart_error(self, result: Result = Result.Error_UART_Overrun) -> None:
        """A UART hardware error: motors stop, the receive restarts, a type-0 frame comes out
        (from the next `advance`; while the board answers, once that answer is out)."""
        if not Result.Error_UART_NegativeTimeout <= result <= Result.Error_UART_Overrun:
            raise ValueError(f"{result!r} is not a UART hardware error")
        self._pending_output += self._answer_out(self._ns)
        if self.hardware.uart.transmitting:
            self._held_uart_errors.append(Result(result))
        else:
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
    def hal_ms(self) -> int:
        """`HAL_GetTick()` now: milliseconds since reset less those lost while answering."""
        return self._now_ms

    @property
    def cpu_busy(self) -> bool:
        """The CPU is inside the interrupt that sends an answer (timers and buttons wait)."""
        return self.hardware.uart.transmitting and self.hardware.uart.busy_until_ns > self._ns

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
