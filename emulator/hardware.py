"""The FMW layer: the board's peripherals (motors, encoders, LED, buzzer, ADC, UART, watchdog).

Each start/init returns False where the HAL refuses because the peripheral already runs."""

from __future__ import annotations

from protocol import FRAME_SIZE, Message, encode

from .physics import PWM_PERIOD, RobotBody

ADC_FULL_SCALE = 4095
ADC_VOLTS_PER_COUNT = 3.3 / ADC_FULL_SCALE * 3.733
"""The firmware's conversion: ADC × 3.3/4095 × 3.733 (so it reads at most about 12.32 V)."""


class Motor:
    """One motor driver channel: direction pin plus a PWM compare value (0..3840)."""

    def __init__(self, body: RobotBody, wheel: int) -> None:
        self._body = body
        self._wheel = wheel
        self.enabled = False

    def enable(self) -> bool:
        """`HAL_TIM_PWM_Start`, then stopped; False (HAL busy, nothing changes) if it runs."""
        if self.enabled:
            return False
        self.enabled = True
        self.stop()
        return True

    def disable(self) -> None:
        """Stop and switch off the PWM channel."""
        self.stop()
        self.enabled = False

    def set_speed(self, duty: int) -> None:
        """Sign is the direction, |duty| clamped to the PWM period; no drive while disabled."""
        if self.enabled:
            self._body.duty[self._wheel] = max(-PWM_PERIOD, min(PWM_PERIOD, int(duty)))

    def stop(self) -> None:
        """Compare value 0: no drive (until the next `set_speed`)."""
        self._body.duty[self._wheel] = 0

    @property
    def duty(self) -> int:
        """The signed PWM applied right now."""
        return self._body.duty[self._wheel]


class Encoder:
    """A quadrature timer counting a wheel's edges (×2 or ×4 per line); a count since `reset`."""

    def __init__(self, body: RobotBody, wheel: int, edges_per_line: int) -> None:
        self._body = body
        self._wheel = wheel
        self.edges_per_line = edges_per_line
        self._base = 0
        self._frozen = 0
        self._offset = 0
        self.running = False

    def _counter(self) -> int:
        """The timer's counter: it follows the wheel only while started."""
        if self.running:
            return self._body.encoder_count(self._wheel, self.edges_per_line) - self._offset
        return self._frozen

    def start(self) -> bool:
        """`HAL_TIM_Encoder_Start`; False (HAL busy: channels already started) if it runs."""
        if self.running:
            return False
        self._offset = self._body.encoder_count(self._wheel, self.edges_per_line) - self._frozen
        self.running = True
        return True

    def stop(self) -> None:
        """Stop counting; the count stays where it is."""
        self._frozen = self._counter()
        self.running = False

    def reset(self) -> None:
        """Zero the count."""
        self._base = self._counter()

    def get_count(self) -> int:
        """Ticks since the last reset (frozen while stopped)."""
        return self._counter() - self._base


class BatterySensor:
    """The ADC channel on the battery divider, converted the firmware's way."""

    def __init__(self, body: RobotBody) -> None:
        self._body = body

    def read_volts(self) -> float:
        """Quantised, saturating reading: ADC × 3.3/4095 × 3.733."""
        counts = round(self._body.volts / ADC_VOLTS_PER_COUNT)
        return max(0, min(ADC_FULL_SCALE, counts)) * ADC_VOLTS_PER_COUNT


class Led:
    """The battery LED: a three-state machine (red, orange, green) behind a PWM channel.

    The state survives init and de-init (only a reset puts it back to red); the LED is
    dark while its PWM is stopped.
    """

    def __init__(self) -> None:
        self.machine = "red"
        self.on = False

    @property
    def state(self) -> str:
        """What a person sees: "off" while the PWM is stopped, else the machine's state."""
        return self.machine if self.on else "off"

    def start(self) -> bool:
        """`HAL_TIM_PWM_Start`; False (HAL busy) if it runs already."""
        if self.on:
            return False
        self.on = True
        return True

    def stop(self) -> None:
        """`HAL_TIM_PWM_Stop`."""
        self.on = False

    def update(self, volts: float, red: float, orange: float, hysteresis: float) -> None:
        """One transition at most per update, as in firmware.md's Battery LED."""
        if self.machine == "red":
            if volts > red + hysteresis:
                self.machine = "orange"
        elif self.machine == "orange":
            if volts <= red - hysteresis:
                self.machine = "red"
            elif volts >= orange + hysteresis:
                self.machine = "green"
        elif self.machine == "green" and volts < orange - hysteresis:
            self.machine = "orange"


class Buzzer:
    """The piezo buzzer: on or off (the firmware's message handler never sounds it)."""

    def __init__(self) -> None:
        self.on = False

    def set(self, on: bool) -> None:
        """Switch the buzzer."""
        self.on = on


ANSWER_LATENCY_NS = 10_000
"""From a window's last byte to its answer's first bit: the DMA interrupt, two CRC runs and
the handler, a few microseconds at 96 MHz. An estimate: any value between 0 and one byte
time (86.8 µs) gives the same line discipline; it only has to be more than nothing, so that
the last byte of a frame sent back to back with the previous one still arrives before that
one's answer is out (and is lost with the rest of its frame, as on the board)."""


class MessageExchange:
    """UART3 with DMA: blind 41-byte receive windows, no marker, answers sent blocking.

    The answer goes out inside the receive-complete interrupt (one frame time on the
    line, after `ANSWER_LATENCY_NS`) and the receive is re-armed only after it. Meanwhile
    the UART holds one byte, which then starts the next window; a second byte overruns
    (everything that arrived meanwhile is lost, the held byte too, and the re-arm reports
    `Error_UART_Overrun`). Times are integer nanoseconds.
    """

    def __init__(self, baud: int | None) -> None:
        self._window = bytearray()
        self.frame_ns = 0
        self.latency_ns = 0
        self.set_baud(baud)
        self.busy_until_ns = 0
        """When the answer being sent is out; until then the receive is not armed."""
        self.busy_since_ns = 0
        """When the interrupt that sends it began (the CPU is inside it until busy_until)."""
        self.transmitting = False
        """An answer went out and the receive is not re-armed yet."""
        self.held: int | None = None
        self.overrun = False
        self.overruns = 0

    def set_baud(self, baud: int | None) -> None:
        """The line rate: an answer takes 41 × 10 / baud s (None: no time at all)."""
        self.frame_ns = round(FRAME_SIZE * 10 * 1_000_000_000 / baud) if baud else 0
        self.latency_ns = ANSWER_LATENCY_NS if baud else 0

    @property
    def pending(self) -> int:
        """Bytes received towards the current window."""
        return len(self._window)

    def busy(self, now_ns: int) -> bool:
        """True while an answer is on its way out (the receive is not armed)."""
        return self.transmitting and now_ns < self.busy_until_ns

    def receive(self, data: bytes) -> bytes | None:
        """Take at most the bytes that complete the window; the window if it did."""
        self._window += data
        if len(self._window) < FRAME_SIZE:
            return None
        window = bytes(self._window)
        self._window.clear()
        return window

    def hold(self, data: bytes) -> None:
        """Bytes arriving while the receive is not armed: one is held, more overrun."""
        for byte in data:
            if self.held is None and not self.overrun:
                self.held = byte
            else:
                self.overrun = True

    def rearm(self) -> bool:
        """The answer is out: re-arm the DMA; True if an overrun is pending (held byte lost)."""
        self.transmitting = False
        if self.overrun:
            self.overrun = False
            self.held = None
            self.overruns += 1
            return True
        if self.held is not None:
            self._window.append(self.held)
            self.held = None
        return False

    def abort_receive(self) -> None:
        """Drop the partial window (after a UART error) and restart the DMA."""
        self._window.clear()

    def transmit(self, message: Message, now_ns: int) -> bytes:
        """The frame to send, always with a real CRC; the line is busy for one frame time."""
        if not self.transmitting:
            self.busy_since_ns = now_ns
        self.busy_until_ns = max(now_ns, self.busy_until_ns) + self.latency_ns + self.frame_ns
        self.transmitting = True
        return encode(message, crc=True)


class SysTick:
    """The HAL's millisecond tick (`HAL_GetTick`), counted by the SysTick interrupt.

    SysTick cannot preempt the priority-0 interrupt that sends an answer, so the ticks due
    while the board answers merge into one: each answer costs the HAL clock its ticks but
    one (about 2.56 ms per answer at 115200 baud).
    """

    def __init__(self) -> None:
        self.lost_ms = 0

    def stall(self, since_ns: int, until_ns: int) -> None:
        """The CPU was inside a priority-0 interrupt from since_ns to until_ns (since boot)."""
        due = until_ns // 1_000_000 - since_ns // 1_000_000
        if due > 1:
            self.lost_ms += due - 1

    def ms(self, ns: int) -> int:
        """HAL_GetTick() at ns since boot (outside a stall)."""
        return ns // 1_000_000 - self.lost_ms


class EmergencyTimer:
    """The watchdog: remembers the last complete window; checked by the 0.889 Hz TIM7."""

    def __init__(self, timeout_ms: int) -> None:
        self.timeout_ms = timeout_ms
        self.last_frame_ms = 0

    def kick(self, now_ms: int) -> None:
        """A complete 41-byte window arrived (even one with a bad CRC)."""
        self.last_frame_ms = now_ms

    def expired(self, now_ms: int) -> bool:
        """More than timeout_ms since the last frame (uint32 arithmetic)."""
        return (now_ms - self.last_frame_ms) % 2**32 > self.timeout_ms


class Hardware:
    """Every peripheral, initialised together from one body, like `fmw_init(&FMW_InitInfo)`."""

    def __init__(self, body: RobotBody, watchdog_ms: int, baud: int | None,
                 edges_per_line: tuple[int, int] = (2, 4)) -> None:
        self.motors = (Motor(body, 0), Motor(body, 1))
        self.encoders = (Encoder(body, 0, edges_per_line[0]), Encoder(body, 1, edges_per_line[1]))
        self.battery = BatterySensor(body)
        self.led = Led()
        self.buzzer = Buzzer()
        self.uart = MessageExchange(baud)
        self.watchdog = EmergencyTimer(watchdog_ms)
        self.systick = SysTick()
