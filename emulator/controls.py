"""The board's inputs from outside, as one-line commands: parsed here, applied to an Emulator.

Pure: `parse` turns a line (`p3dx-emulator --control` on stdin) or a REST body's fields into a
`BoardAction`; `apply` does it to an `Emulator` (the caller holds whatever lock it needs).
Both refuse bad input with a ValueError that says what is wrong, and then change nothing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from protocol import Result

if TYPE_CHECKING:
    from .board import Emulator
    from .config import EmulatorConfig

UART_ERRORS = {
    "pe": Result.Error_UART_Parity,
    "ne": Result.Error_UART_Noise,
    "fe": Result.Error_UART_Frame,
    "ore": Result.Error_UART_Overrun,
    "rto": Result.Error_UART_ReceiveTimeoutElapsed,
}
"""`uart-error` codes and the result the board's type-0 frame then carries."""

SIMPLE = ("user-press", "user-release", "user-short", "user-long", "motors-press",
          "motors-release", "motors-click", "dump")
ACTIONS = (*SIMPLE, "uart-error", "battery")

HELP = """\
board controls (--control: one command a line on stdin; the same actions as the demo's
POST /api/demo/board):
  user-press, user-release   the user button down / up. Either edge within 200 ms of the
                             last one the firmware took is ignored (so is a press released
                             within 200 ms); released after < 2 s: Emergency_Begin; after
                             >= 2 s: Emergency_End, in any mode (from Run after ModeChange_Run
                             that is Config, motors driving, no watchdog). Both times are
                             the board's HAL milliseconds, which stop while it answers
                             (about 2.6 ms per answer): a host polling at 50 Hz makes 2 s of
                             HAL time about 2.3 s of yours
  user-short, user-long      press and release once the HAL clock has counted 300 ms / 2050 ms
  motors-press, motors-release
                             the motors button down / up; only the press has an interrupt
                             (falling edge): it toggles the motor drivers off or on, in any
                             mode, unless within 200 ms of the last press taken
  motors-click               press and release
  uart-error pe|ne|fe|ore|rto
                             a UART error: motors stopped until the next control tick, the
                             partial window dropped, a type-0 frame with Error_UART_Parity/
                             Noise/Frame/Overrun/ReceiveTimeoutElapsed. pe and rto cannot
                             happen on this board (8N1 without parity, receiver timeout off):
                             they only exercise a host's handling of those codes
  battery VOLTS              the battery's open-circuit voltage, within the emulated
                             battery's empty and full (11.0 to 12.9 V by default)
  dump                       the firmware's state as one JSON line on stderr
There is no fault-pin action: this firmware configures no interrupt for the motor drivers'
fault pins, so the real board never reacts to them (Error_FaultPinTriggered is never sent).
"""


@dataclass(frozen=True)
class BoardAction:
    """One thing done to the board: a button edge, a UART error, a battery voltage, a dump."""

    name: str
    uart_error: str | None = None
    volts: float | None = None

    def __post_init__(self) -> None:
        """Only whole, meaningful actions exist."""
        if self.name not in ACTIONS:
            raise ValueError(f"unknown board action {self.name!r}; one of: {', '.join(ACTIONS)}")
        if self.name == "uart-error" and self.uart_error not in UART_ERRORS:
            raise ValueError(f"uart-error takes one of {'|'.join(UART_ERRORS)}, "
                             f"got {self.uart_error!r}")
        if self.name == "battery" and not (isinstance(self.volts, int | float)
                                           and math.isfinite(self.volts)):
            raise ValueError(f"battery takes a voltage in volts, got {self.volts!r}")
        if self.name != "uart-error" and self.uart_error is not None:
            raise ValueError(f"{self.name} takes no UART error code")
        if self.name != "battery" and self.volts is not None:
            raise ValueError(f"{self.name} takes no voltage")


def parse(line: str) -> BoardAction:
    """One command line ("user-press", "uart-error fe", "battery 11.8") as an action."""
    words = line.split()
    if not words:
        raise ValueError("empty command")
    name, arguments = words[0].lower(), words[1:]
    if name in SIMPLE:
        if arguments:
            raise ValueError(f"{name} takes no argument, got {' '.join(arguments)!r}")
        return BoardAction(name)
    if name == "uart-error":
        if len(arguments) != 1:
            raise ValueError(f"uart-error takes one of {'|'.join(UART_ERRORS)}")
        return BoardAction(name, uart_error=arguments[0].lower())
    if name == "battery":
        if len(arguments) != 1:
            raise ValueError("battery takes one voltage, e.g. 'battery 11.8'")
        try:
            volts = float(arguments[0])
        except ValueError:
            raise ValueError(f"battery takes a voltage in volts, got {arguments[0]!r}") from None
        return BoardAction(name, volts=volts)
    raise ValueError(f"unknown command {name!r}; one of: {', '.join(ACTIONS)}")


def check(action: BoardAction, config: EmulatorConfig) -> None:
    """ValueError if this board could never take the action (a voltage its battery cannot
    have); what the board's state refuses (a button already down) only `apply` can tell."""
    if action.name == "battery":
        assert action.volts is not None
        low, high = config.battery_empty_v, config.battery_full_v
        if not low <= action.volts <= high:
            raise ValueError(f"battery voltage must be within {low} and {high} V "
                             f"(the emulated battery's empty and full), got {action.volts}")


def apply(action: BoardAction, emulator: Emulator) -> dict[str, Any] | None:
    """Do it to the board now; the board's state for "dump", else None. ValueError (and no
    change) for an action `check` refuses or the board's state refuses (a button already
    down or up)."""
    check(action, emulator.config)
    name = action.name
    if name == "dump":
        return board_state(emulator)
    if name == "battery":
        assert action.volts is not None
        emulator.battery_voltage = action.volts
    elif name == "uart-error":
        assert action.uart_error is not None
        emulator.trigger_uart_error(UART_ERRORS[action.uart_error])
    elif name in ("user-press", "user-release"):
        emulator.set_user_button(name == "user-press")
    elif name in ("user-short", "user-long"):
        emulator.press_user_button(long=name == "user-long")
    elif name in ("motors-press", "motors-release"):
        emulator.set_motors_button(name == "motors-press")
    else:
        emulator.press_motors_button()
    return None


def board_state(emulator: Emulator) -> dict[str, Any]:
    """What the firmware holds (never sent over the wire) and what the robot does, as JSON."""
    fw, hw = emulator.firmware, emulator.hardware
    state = fw.state
    previous = state.previous_mode
    return {
        "mode": state.mode.name.lower(),
        "previous_mode": previous.name.lower() if previous is not None else None,
        "firmware": emulator.config.firmware,
        "uptime": round(emulator.uptime, 6),
        "hal_ms": emulator.hal_ms,
        "setpoints": list(state.setpoints),
        "motors_enabled": [m.enabled for m in hw.motors],
        "duty": list(emulator.duty),
        "encoders_running": [e.running for e in hw.encoders],
        "control_running": state.control_running,
        "measured_speeds": list(state.speeds),
        "wheel_speeds": list(emulator.wheel_speeds),
        "user_button": "down" if emulator.user_pressed else "up",
        "motors_button": "down" if emulator.motors_pressed else "up",
        "led": emulator.led_state,
        "battery_volts": round(emulator.battery_voltage, 4),
        "battery_read_volts": round(hw.battery.read_volts(), 4),
        "ms_since_last_window": emulator.hal_ms - hw.watchdog.last_frame_ms,
        "pending_bytes": emulator.pending_bytes,
        "overruns": hw.uart.overruns,
        "odometry": emulator.odometry._asdict(),
        "truth": emulator.ground_truth._asdict(),
    }
