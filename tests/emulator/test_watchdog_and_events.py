"""Watchdog timing in virtual time, buttons, the fault pin, UART errors and the battery LED."""

from __future__ import annotations

import pytest

from emulator import Emulator, EmulatorConfig, Mode, load_profile
from emulator.hardware import ADC_VOLTS_PER_COUNT
from protocol import (
    FRAME_SIZE,
    ConfigLed,
    EmergencyBegin,
    EmergencyEnd,
    MessageType,
    ModeChangeConfig,
    ModeChangeRun,
    Result,
    RunGetStatus,
    RunSetVelocity,
    encode,
)
from protocol.messages import Message

from .conftest import answer, drive_config, raw_frame, send

SLOW_LOOP = EmulatorConfig(control_hz=100.0)
"""For tests about something else than the control loop: fewer ticks to simulate."""
CHECK_S = 10800 * 10000 / 96e6
"""TIM7's period: 1.125 s (0.889 Hz, firmware.md item 4)."""


def time_to_emergency(emulator: Emulator, step: float = 0.001) -> float:
    """Advance in small steps until Emergency; return the virtual time it happened."""
    start = emulator.now
    while emulator.mode is not Mode.EMERGENCY:
        emulator.advance(step)
        assert emulator.now < start + 10.0, "watchdog never fired"
    return emulator.now


@pytest.mark.parametrize("last_frame_at", [0.0, 0.25, 0.999, 1.0, 1.2, 1.5, 1.9])
def test_watchdog_fires_between_2_and_3_125_s_after_the_last_frame(last_frame_at: float) -> None:
    emulator = Emulator()
    send(emulator, ModeChangeRun())
    emulator.advance(last_frame_at)
    sent = emulator.now
    emulator.feed(encode(RunGetStatus()))
    silence = time_to_emergency(emulator) - sent
    assert 2.0 < silence <= 2.0 + CHECK_S + 0.001
    checks = emulator.now / CHECK_S
    assert checks == pytest.approx(round(checks), abs=0.001)  # on the 0.889 Hz check (±1 step)


def test_watchdog_threshold_is_more_than_2000_ms() -> None:
    """Last frame at exactly 1.375 s: the check at 3.375 s sees 2000 ms (not more), 4.5 s fires."""
    emulator = Emulator()
    send(emulator, ModeChangeRun())
    emulator.advance(1.375 - emulator.now)
    emulator.feed(encode(RunGetStatus()))
    emulator.advance(3.375 - emulator.now)
    assert emulator.mode is Mode.RUN
    assert time_to_emergency(emulator) == pytest.approx(4 * CHECK_S)


def test_any_complete_window_feeds_the_watchdog_even_a_bad_crc() -> None:
    emulator = Emulator(SLOW_LOOP)
    send(emulator, ModeChangeRun())
    for _ in range(10):
        emulator.advance(1.5)
        (frame,) = [emulator.feed(raw_frame(7, crc=0xDEADBEEF))]
        assert frame[39] == Result.Error_UART_Crc
    assert emulator.mode is Mode.RUN


def test_stray_bytes_and_fillers_short_of_a_window_do_not_feed_the_watchdog() -> None:
    """firmware.md item 11: only complete 41-byte windows reset the count."""
    emulator = Emulator()
    send(emulator, ModeChangeRun())
    sent = emulator.now
    for _ in range(40):
        emulator.advance(0.07)
        assert emulator.feed(b"\x00") == b""
    assert emulator.pending_bytes == 40
    assert time_to_emergency(emulator) - sent <= 2.0 + CHECK_S + 0.001


def test_frames_lost_to_an_overrun_do_not_feed_the_watchdog() -> None:
    emulator = Emulator()
    send(emulator, ModeChangeRun())
    emulator.advance(1.0)
    sent = emulator.now
    out = emulator.feed(encode(RunGetStatus()) * 2)  # the second one arrives during the answer
    assert len(out) == FRAME_SIZE
    emulator.advance(1.0)
    emulator.feed(encode(RunGetStatus())[:20])  # never completes a window
    fired = time_to_emergency(emulator)
    assert 2.0 < fired - sent <= 2.0 + CHECK_S + 0.001


def test_watchdog_only_checks_in_run() -> None:
    emulator = Emulator()
    emulator.advance(10.0)
    assert emulator.mode is Mode.CONFIG
    emulator.feed(encode(ModeChangeRun()))
    assert time_to_emergency(emulator, 0.01) == pytest.approx(11 * CHECK_S, abs=0.01)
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
    emulator.advance(1.0)
    emulator.press_user_button()
    emulator.advance(0.5)
    assert emulator.mode is Mode.EMERGENCY
    assert not any(m.enabled for m in emulator.hardware.motors)
    emulator.press_user_button(long=True)
    emulator.advance(1.9)
    assert emulator.mode is Mode.EMERGENCY  # still held
    emulator.advance(0.2)
    assert emulator.mode is Mode.RUN
    assert all(m.enabled for m in emulator.hardware.motors)


def test_a_press_released_within_200_ms_is_ignored() -> None:
    emulator = drive_config()
    emulator.advance(1.0)
    emulator.press_user_button(held=0.15)
    emulator.advance(0.5)
    assert emulator.mode is Mode.RUN
    emulator.press_user_button(held=0.25)
    emulator.advance(0.5)
    assert emulator.mode is Mode.EMERGENCY
    with pytest.raises(ValueError, match="still held"):
        emulator.press_user_button()
        emulator.press_user_button()


def test_long_press_in_run_enters_config_driving_on_with_no_watchdog() -> None:
    """firmware.md item 13: emergency-end in Run goes to the remembered mode, Config; the
    motors keep driving at the setpoint, GetStatus/SetVelocity answer 22, Config_* answer Ok,
    nothing but Emergency_Begin stops it."""
    emulator = drive_config()
    send(emulator, RunSetVelocity(0.3, 0.0))
    emulator.advance(1.0)
    emulator.press_user_button(long=True)
    for _ in range(21):  # the host keeps polling while someone holds the button
        emulator.advance(0.1)
        if emulator.mode is Mode.RUN:
            assert send(emulator, RunGetStatus()).result == Result.Ok
    assert emulator.mode is Mode.CONFIG
    refused: list[Message] = [RunGetStatus(), RunSetVelocity(0.0, 0.0), ModeChangeConfig()]
    for message in refused:
        assert send(emulator, message).result == Result.Error_Command_NotAvailable
    profile = load_profile()
    for message in (profile.robot, profile.pid, profile.led):
        assert send(emulator, message).result == Result.Ok
    assert send(emulator, ModeChangeRun()).result == Result.Error_Hal  # encoders still busy
    moved = emulator.ground_truth.x
    emulator.advance(5.0)  # silence: no watchdog outside Run
    assert emulator.ground_truth.x - moved == pytest.approx(1.5, rel=0.05)
    assert emulator.mode is Mode.CONFIG
    assert send(emulator, EmergencyBegin()).result == Result.Ok
    emulator.advance(1.0)
    assert emulator.wheel_speeds == pytest.approx((0.0, 0.0), abs=1e-3)
    # Emergency_End goes back to Config and restarts the motors: the loop never stopped
    assert send(emulator, EmergencyEnd()).result == Result.Ok
    emulator.advance(1.0)
    assert emulator.mode is Mode.CONFIG and emulator.wheel_speeds[0] > 0.2


def test_fixed_firmware_long_press_outside_emergency_does_nothing() -> None:
    emulator = drive_config(Emulator(EmulatorConfig(firmware="fixed")))
    emulator.advance(1.0)
    emulator.press_user_button(long=True)
    for _ in range(21):
        emulator.advance(0.1)
        send(emulator, RunGetStatus())
    assert emulator.mode is Mode.RUN


def test_motors_button_toggles_the_drivers() -> None:
    emulator = drive_config()
    send(emulator, RunSetVelocity(0.3, 0.0))
    emulator.advance(0.3)  # its debounce counts from 0: the first 200 ms after reset are dead
    emulator.press_motors_button()
    emulator.advance(0.5)
    assert emulator.duty == (0, 0)
    emulator.press_motors_button()
    emulator.advance(0.05)
    assert emulator.duty[0] > 0


def test_fault_pin_never_fires_on_the_stock_firmware() -> None:
    """firmware.md item 9: the fault pins are timer pins with no interrupt set up."""
    emulator = drive_config()
    send(emulator, RunSetVelocity(0.3, 0.0))
    emulator.advance(0.5)
    emulator.trigger_motor_fault()
    assert emulator.advance(0.5) == b""
    assert emulator.firmware.state.control_running
    assert emulator.wheel_speeds[0] > 0.2


def test_fixed_firmware_fault_pin_stops_motors_and_loop_and_sends_unsolicited_frame() -> None:
    emulator = drive_config(Emulator(EmulatorConfig(firmware="fixed")))
    send(emulator, RunSetVelocity(0.3, 0.0))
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
    emulator.settle()
    assert send(emulator, RunGetStatus()).result == Result.Ok
    with pytest.raises(ValueError, match="not a UART"):
        emulator.trigger_uart_error(Result.Ok)


def test_uart_error_stops_the_motors_for_one_control_tick_only() -> None:
    """firmware.md item 10: the next tick drives on at the setpoint; type 0 is not a stop."""
    emulator = drive_config()
    send(emulator, RunSetVelocity(0.3, 0.0))
    emulator.advance(1.0)
    before = emulator.duty
    emulator.trigger_uart_error(Result.Error_UART_Frame)
    assert emulator.duty == (0, 0)
    emulator.advance(emulator.line_free_at - emulator.now - 1e-6)  # its type-0 frame stalls
    assert emulator.duty == (0, 0)  # the loop: no tick while it goes out
    emulator.advance(1e-6)  # the merged tick (it reads a speed too high: see test_stall)
    assert emulator.duty != (0, 0)
    emulator.advance(1 / emulator.config.control_hz)  # and the next one drives on
    assert emulator.duty[0] > 0 and emulator.duty[1] > 0
    assert abs(emulator.duty[0] - before[0]) < 1500
    emulator.advance(1.0)
    assert emulator.wheel_speeds[0] == pytest.approx(0.3, rel=0.05)


def led_after(emulator: Emulator, volts: float, updates: int = 3) -> str:
    """Set the battery, let `updates` LED periods pass, return the LED state."""
    emulator.battery_voltage = volts
    for _ in range(updates):
        emulator.feed(encode(RunGetStatus()))
        emulator.advance(0.1)
    return emulator.led_state


def test_battery_led_moves_with_hysteresis() -> None:
    emulator = Emulator()
    send(emulator, ConfigLed(11.5, 12.0, 0.1, 100))
    assert emulator.led_state == "off"
    send(emulator, ModeChangeRun())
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
    emulator = drive_config(Emulator(SLOW_LOOP))
    start = emulator.battery_voltage
    emulator.feed(encode(RunSetVelocity(1.0, 0.0)))
    for _ in range(100):
        emulator.advance(1.0)
        emulator.feed(encode(RunGetStatus()))
    assert emulator.battery_voltage < start - 0.01
    assert emulator.body.charge < 1.0


def test_emergency_end_in_run_keeps_the_remembered_mode_after_button_entry() -> None:
    emulator = Emulator()
    emulator.advance(1.0)
    emulator.press_user_button()
    emulator.advance(0.5)
    assert emulator.mode is Mode.EMERGENCY
    assert answer(emulator.feed(encode(EmergencyEnd()))).result == Result.Ok
    assert emulator.mode is Mode.CONFIG
