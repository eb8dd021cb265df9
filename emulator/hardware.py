"""The FMW layer: the board's peripherals (motors, encoders, LED, buzzer, ADC, UART, watchdog)."""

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

    def enable(self) -> None:
        """Start the PWM channel, stopped."""
        self.enabled = True
        self.stop()

    def disable(self) -> None:
        """Stop and switch off the PWM channel."""
        self.stop()
        self.enabled = False

    def set_speed(self, duty: int) -> None:
        """Sign is the direction, |duty| clamped to the PWM period; ignored while disabled."""
        if self.enabled:
            self._body.duty[self._wheel] = max(-PWM_PERIOD, min(PWM_PERIOD, int(duty)))

    def stop(self) -> None:
        """Compare value 0: no drive."""
        self._body.duty[self._wheel] = 0

    @property
    def duty(self) -> int:
        """The signed PWM applied right now."""
        return self._body.duty[self._wheel]


class Encoder:
    """A quadrature timer counting a wheel's ticks; `get_count` is the count since `reset`."""

    def __init__(self, body: RobotBody, wheel: int) -> None:
        self._body = body
        self._wheel = wheel
        self._base = 0
        self.running = False

    def start(self) -> None:
        """Start counting from zero."""
        self.running = True
        self.reset()

    def stop(self) -> None:
        """Stop counting."""
        self.running = False

    def reset(self) -> None:
        """Zero the count."""
        self._base = self._body.encoder_count(self._wheel)

    def get_count(self) -> int:
        """Ticks since the last reset (0 while stopped)."""
        if not self.running:
            return 0
        return self._body.encoder_count(self._wheel) - self._base


class BatterySensor:
    """The ADC channel on the battery divider, converted the firmware's way."""

    def __init__(self, body: RobotBody) -> None:
        self._body = body

    def read_volts(self) -> float:
        """Quantised, saturating reading: ADC × 3.3/4095 × 3.733."""
        counts = round(self._body.volts / ADC_VOLTS_PER_COUNT)
        return max(0, min(ADC_FULL_SCALE, counts)) * ADC_VOLTS_PER_COUNT


class Led:
    """The battery LED: three states (red, orange, green) with hysteresis; "off" when stopped."""

    def __init__(self) -> None:
        self.state = "off"

    def start(self) -> None:
        """Switch on, starting at red until the first readings move it up."""
        self.state = "red"

    def stop(self) -> None:
        """Switch off."""
        self.state = "off"

    def update(self, volts: float, red: float, orange: float, hysteresis: float) -> None:
        """One transition at most per update, as in firmware.md's Battery LED."""
        if self.state == "red":
            if volts > red + hysteresis:
                self.state = "orange"
        elif self.state == "orange":
            if volts <= red - hysteresis:
                self.state = "red"
            elif volts >= orange + hysteresis:
                self.state = "green"
        elif self.state == "green" and volts < orange - hysteresis:
            self.state = "orange"


class Buzzer:
    """The piezo buzzer: on or off (the firmware's message handler never sounds it)."""

    def __init__(self) -> None:
        self.on = False

    def set(self, on: bool) -> None:
        """Switch the buzzer."""
        self.on = on


class MessageExchange:
    """UART3 with DMA: blind 41-byte receive windows, no marker, no resynchronisation."""

    def __init__(self) -> None:
        self._window = bytearray()

    @property
    def pending(self) -> int:
        """Bytes received towards the current window."""
        return len(self._window)

    def receive(self, data: bytes) -> list[bytes]:
        """Take bytes in; return each completed 41-byte window, whatever it contains."""
        self._window += data
        windows = []
        while len(self._window) >= FRAME_SIZE:
            windows.append(bytes(self._window[:FRAME_SIZE]))
            del self._window[:FRAME_SIZE]
        return windows

    def abort_receive(self) -> None:
        """Drop the partial window (after a UART error) and restart the DMA."""
        self._window.clear()

    def transmit(self, message: Message) -> bytes:
        """The frame to send, always with a real CRC."""
        return encode(message, crc=True)


class EmergencyTimer:
    """The watchdog: remembers the last received frame; checked by a 1 Hz timer."""

    def __init__(self, timeout_ms: int) -> None:
        self.timeout_ms = timeout_ms
        self.last_frame_ms = 0

    def kick(self, now_ms: int) -> None:
        """A frame arrived (any frame, even one with a bad CRC)."""
        self.last_frame_ms = now_ms

    def expired(self, now_ms: int) -> bool:
        """More than timeout_ms since the last frame."""
        return now_ms - self.last_frame_ms > self.timeout_ms


class Hardware:
    """Every peripheral, initialised together from one body, like `fmw_init(&FMW_InitInfo)`."""

    def __init__(self, body: RobotBody, watchdog_ms: int) -> None:
        self.motors = (Motor(body, 0), Motor(body, 1))
        self.encoders = (Encoder(body, 0), Encoder(body, 1))
        self.battery = BatterySensor(body)
        self.led = Led()
        self.buzzer = Buzzer()
        self.uart = MessageExchange()
        self.watchdog = EmergencyTimer(watchdog_ms)
