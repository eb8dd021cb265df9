"""Watchdog timing in virtual time, buttons, the fault pin, UART errors and the battery LED."""

from __future__ import annotations

import pytest

from emulator import Emulator, Mode
from emulator.hardware import ADC_VOLTS_PER_COUNT
from protocol import (
    FRAME_SIZE,
    ConfigLed,
    EmergencyEnd,
    MessageType,
    ModeChangeRun,
    Result,
    RunGetStatus,
    RunSetVelocity,
    encode,
)

from .conftest import answer, drive_config, raw_frame


def time_to_emergency(emulator: Emulator, step: float = 0.001) -> float:
    """Advance in small steps until Emergency; return the virtual time it happened."""
    start = emulator.now
    while emulator.mode is not Mode.EMERGENCY:
        emulator.advance(step)
        assert emulator.now < start + 10.0, "watchdog never fired"
    return emulator.now


@pytest.mark.parametrize("last_frame_at", [0.0, 0.25, 0.999, 1.0, 1.5, 2.7])
def test_watchdog_fires_between_2_and_3_s_after_the_last_frame(last_frame_at: float) -> None:
    emulator = Emulator()
    emulator.feed(encode(ModeChangeRun()))
    emulator.advance(last_frame_at)
    emulator.feed(encode(RunGetStatus()))
    silence = time_to_emergency(emulator) - last_frame_at
    assert 2.0 < silence <= 3.0 + 0.001
    assert emulator.now == pytest.approx(round(emulator.now))  # on a 1 Hz check


def test_watchdog_threshold_is_more_than_2000_ms() -> None:
    """Last frame at exactly t = 1 s: the check at 3 s sees 2000 ms (not more), 4 s fires."""
    emulator = Emulator()
    emulator.feed(encode(ModeChangeRun()))
    emulator.advance(1.0)
    emulator.feed(encode(RunGetStatus()))
    emulator.advance(2.0)
    assert emulator.mode is Mode.RUN
    assert time_to_emergency(emulator) == pytest.approx(4.0)


def test_any_frame_feeds_the_watchdog_even_a_bad_crc() -> None:
    emulator = Emulator()
    emulator.feed(encode(ModeChangeRun()))
    for _ in range(10):
        emulator.advance(1.5)
        (frame,) = [emulator.feed(raw_frame(7, crc=0xDEADBEEF))]
        assert frame[39] == Result.Error_UART_Crc
    assert emulator.mode is Mode.RUN


def test_watchdog_only_checks_in_run() -> None:
    emulator = Emulator()
    emulator.advance(10.0)
    assert emulator.mode is Mode.CONFIG
    emulator.feed(encode(ModeChangeRun()))
    assert time_to_emergency(emulator, 0.01) == pytest.approx(13.0)
    assert emulator.firmware.state.previous_mode is Mode.RUN


def test_watchdog_stop_keeps_setpoints_and_stops_the_robot() -> None:
    emulator = drive_config()
    emulator.feed(encode(RunSetVelocity(0.3, 0.0)))
    time_to_emergency(emulator, 0.01)
    assert emulator.duty == (0, 0)
    emulator.advance(1.0)
    assert emulator.wheel_speeds == pytest.approx((0.0, 0.0), abs=1e-3)
    assert emulator.setpoints[0] == pytest.approx(0.3)


def test_user_button_short_enters_and_long_leaves_emergency() -> None:
    emulator = drive_config()
    emulator.press_user_button()
    assert emulator.mode is Mode.EMERGENCY
    assert not any(m.enabled for m in emulator.hardware.motors)
    emulator.press_user_button(long=True)
    assert emulator.mode is Mode.RUN
    assert all(m.enabled for m in emulator.hardware.motors)


def test_motors_button_toggles_the_drivers() -> None:
    emulator = drive_config()
    emulator.feed(encode(RunSetVelocity(0.3, 0.0)))
    emulator.press_motors_button()
    emulator.advance(0.5)
    assert emulator.duty == (0, 0)
    emulator.press_motors_button()
    emulator.advance(0.05)
    assert emulator.duty[0] > 0


def test_fault_pin_stops_motors_and_loop_and_sends_unsolicited_frame() -> None:
    emulator = drive_config()
    emulator.feed(encode(RunSetVelocity(0.3, 0.0)))
    emulator.advance(0.5)
    emulator.trigger_motor_fault()
    out = emulator.advance(0.01)
    assert len(out) == FRAME_SIZE
    fault = answer(out)
    assert fault.type is MessageType.Response and fault.result == Result.Error_FaultPinTriggered
    assert emulator.duty == (0, 0)
    assert not emulator.firmware.state.control_running
    assert emulator.advance(1.0) == b""  # sent once
    assert emulator.wheel_speeds[0] < 0.01
    assert emulator.mode is Mode.RUN


def test_uart_error_answers_type_none_and_aborts_the_window() -> None:
    emulator = drive_config()
    emulator.feed(encode(RunGetStatus())[:30])
    emulator.trigger_uart_error(Result.Error_UART_Noise)
    error = answer(emulator.advance(0.0))
    assert error.type is MessageType.None_ and error.result == Result.Error_UART_Noise
    assert emulator.pending_bytes == 0
    assert answer(emulator.feed(encode(RunGetStatus()))).result == Result.Ok
    with pytest.raises(ValueError, match="not a UART"):
        emulator.trigger_uart_error(Result.Ok)


def led_after(emulator: Emulator, volts: float, updates: int = 3) -> str:
    """Set the battery, let `updates` LED periods pass, return the LED state."""
    emulator.battery_voltage = volts
    for _ in range(updates):
        emulator.feed(encode(RunGetStatus()))
        emulator.advance(0.1)
    return emulator.led_state


def test_battery_led_moves_with_hysteresis() -> None:
    emulator = Emulator()
    emulator.feed(encode(ConfigLed(11.5, 12.0, 0.1, 100)))
    assert emulator.led_state == "off"
    emulator.feed(encode(ModeChangeRun()))
    assert led_after(emulator, 12.2) == "green"
    assert led_after(emulator, 11.95) == "green"  # within the hysteresis band
    assert led_after(emulator, 11.85) == "orange"
    assert led_after(emulator, 12.05) == "orange"  # not yet orange + hysteresis
    assert led_after(emulator, 11.45) == "orange"
    assert led_after(emulator, 11.35) == "red"
    assert led_after(emulator, 11.55) == "red"
    assert led_after(emulator, 11.65) == "orange"


def test_default_led_never_reaches_green_because_the_adc_saturates() -> None:
    """ADC × 3.3/4095 × 3.733 tops out at 12.32 V, below the default 12.5 V + 0.05 V."""
    emulator = Emulator()
    emulator.feed(encode(ModeChangeRun()))
    assert emulator.battery_voltage > 12.8
    assert emulator.hardware.battery.read_volts() == pytest.approx(4095 * ADC_VOLTS_PER_COUNT)
    assert led_after(emulator, 12.9, updates=10) == "orange"


def test_battery_sags_with_use() -> None:
    emulator = drive_config()
    start = emulator.battery_voltage
    emulator.feed(encode(RunSetVelocity(1.0, 0.0)))
    for _ in range(100):
        emulator.advance(1.0)
        emulator.feed(encode(RunGetStatus()))
    assert emulator.battery_voltage < start - 0.01
    assert emulator.body.charge < 1.0


def test_emergency_end_in_run_keeps_the_remembered_mode_after_button_entry() -> None:
    emulator = Emulator()
    emulator.press_user_button()
    assert emulator.mode is Mode.EMERGENCY
    assert answer(emulator.feed(encode(EmergencyEnd()))).result == Result.Ok
    assert emulator.mode is Mode.CONFIG
