"""The firmware's bugs that need a reset (firmware.md items 7, 8, 12), the fixed firmware, and
power-cycling the board (pure and through the transport)."""

from __future__ import annotations

import dataclasses
import time

import pytest
import serial

from emulator import Emulator, EmulatorConfig, Mode, load_profile
from emulator.cli import build_parser, config_from_args
from emulator.transport import serve_tcp
from protocol import (
    FRAME_SIZE,
    ConfigLed,
    ConfigRobot,
    EmergencyBegin,
    ModeChangeRun,
    Result,
    RunGetStatus,
    RunSetVelocity,
    encode,
)

from .conftest import answer, drive_config, send

FIXED = EmulatorConfig(firmware="fixed")
BAD_LEDS = [ConfigLed(0.0, 12.0, 0.05, 200), ConfigLed(11.5, -1.0, 0.05, 200),
            ConfigLed(11.5, 12.0, -0.01, 200)]


@pytest.mark.parametrize("bad", BAD_LEDS)
def test_bad_led_voltages_are_accepted_then_brick_run_until_a_reset(bad: ConfigLed) -> None:
    """Item 7: Config_LED checks only the period; the LED init at ModeChange_Run refuses the
    voltages (1) after starting the encoders and motors, and every later ModeChange_Run
    fails with Error_Hal (the encoder channels stay busy), even after a valid Config_LED."""
    emulator = Emulator()
    assert send(emulator, bad).result == Result.Ok
    assert send(emulator, ModeChangeRun()).result == Result.Error_InvalidArguments
    assert emulator.mode is Mode.CONFIG
    assert all(e.running for e in emulator.hardware.encoders)
    assert all(m.enabled for m in emulator.hardware.motors)
    assert not emulator.firmware.state.control_running
    assert send(emulator, load_profile().led).result == Result.Ok
    for _ in range(3):
        assert send(emulator, ModeChangeRun()).result == Result.Error_Hal
    assert send(emulator, RunGetStatus()).result == Result.Error_Command_NotAvailable
    emulator.power_cycle()
    drive_config(emulator)
    assert emulator.mode is Mode.RUN


@pytest.mark.parametrize("bad", BAD_LEDS)
def test_fixed_firmware_refuses_bad_led_voltages_at_config(bad: ConfigLed) -> None:
    emulator = Emulator(FIXED)
    assert send(emulator, bad).result == Result.Error_InvalidArguments
    assert emulator.firmware.state.led == ConfigLed(11.5, 12.5, 0.05, 200)
    assert send(emulator, ModeChangeRun()).result == Result.Ok


def test_pose_is_all_zeros_until_the_first_control_tick() -> None:
    """Item 8: before the first tick orientation_x = orientation_y = 0; then (1, 0)."""
    emulator = Emulator()
    assert send(emulator, ModeChangeRun()).result == Result.Ok
    emulator.firmware.state.control_running = True
    before = emulator.firmware.odometry.orientation
    assert (before == (0.0, 0.0) and not emulator.firmware.odometry.updated) or before == (1.0, 0.0)
    fresh = Emulator(EmulatorConfig(control_hz=1.0))  # no tick for a second
    send(fresh, ModeChangeRun())
    status = send(fresh, RunGetStatus())
    assert (status.orientation_x, status.orientation_y) == (0.0, 0.0)
    fresh.advance(1.0)
    status = send(fresh, RunGetStatus())
    assert (status.orientation_x, status.orientation_y) == (1.0, 0.0)
    fixed = Emulator(dataclasses.replace(FIXED, control_hz=1.0))
    send(fixed, ModeChangeRun())
    assert send(fixed, RunGetStatus()).orientation_x == 1.0


def test_ticks_per_revolution_of_2_31_or_more_is_stored_negative_and_runs_away() -> None:
    """Item 12: the check is on the unsigned field, the store is int32: 2³¹ + 19150 reads as
    a negative number, distances come out backwards and the loop drives at full duty."""
    profile = load_profile()
    huge = dataclasses.replace(profile.robot, ticks_per_revolution_left=2**31 + 38300,
                               ticks_per_revolution_right=2**32 - 76600)
    emulator = Emulator(EmulatorConfig(control_hz=100.0))
    assert send(emulator, huge).result == Result.Ok
    stored = emulator.firmware.state.robot
    assert stored.ticks_per_revolution_left == -(2**31) + 38300
    assert stored.ticks_per_revolution_right == -76600
    backwards = dataclasses.replace(huge, ticks_per_revolution_left=2**32 - 38300)
    drive_config(emulator, robot=backwards)
    send(emulator, RunSetVelocity(0.2, 0.0))
    for _ in range(20):
        emulator.advance(0.1)
        send(emulator, RunGetStatus())
    assert emulator.duty == (3840, 3840)  # both wheels read backwards: full forward duty
    assert min(emulator.wheel_speeds) > 1.0  # far past the 0.2 m/s asked for
    assert emulator.odometry.x < -1.0 and emulator.ground_truth.x > 1.0


def test_fixed_firmware_refuses_ticks_per_revolution_of_2_31_or_more() -> None:
    emulator = Emulator(FIXED)
    huge = ConfigRobot(0.33, 0.6, 0.6, 2**31, 76600)
    assert send(emulator, huge).result == 19
    assert emulator.firmware.state.robot.ticks_per_revolution_left == 19150


def test_power_cycle_puts_the_firmware_back_to_power_up_and_leaves_the_robot() -> None:
    emulator = drive_config()
    send(emulator, RunSetVelocity(0.3, 0.2))
    for _ in range(20):
        emulator.advance(0.1)
        send(emulator, RunGetStatus())
    where, now = emulator.ground_truth, emulator.now
    emulator.power_cycle()
    assert emulator.mode is Mode.CONFIG
    assert emulator.firmware.state.robot == ConfigRobot(0.3, 0.2 * 3.141592653589793,
                                                        0.2 * 3.141592653589793, 19150, 19150)
    assert emulator.setpoints == (0.0, 0.0) and emulator.duty == (0, 0)
    assert emulator.odometry.x == 0.0 and emulator.uptime == 0.0 and emulator.now == now
    assert emulator.ground_truth == where
    assert emulator.led_state == "off"
    emulator.advance(1.0)
    assert emulator.wheel_speeds == pytest.approx((0.0, 0.0), abs=1e-3)  # coasted to a stop
    emulator.advance(1.0)
    send(emulator, ModeChangeRun())
    status = send(emulator, RunGetStatus())
    assert status.delta_millis == pytest.approx(2000, abs=10)  # HAL tick from the reset
    assert emulator.mode is Mode.RUN


def test_handle_power_cycle_is_thread_safe_and_keeps_the_port() -> None:
    with serve_tcp(baud=115200) as handle, serial.serial_for_url(handle.url, timeout=5.0) as port:
        port.write(encode(ModeChangeRun()))
        assert answer(port.read(FRAME_SIZE)).result == Result.Ok
        time.sleep(0.02)
        handle.power_cycle()
        with handle.lock:
            assert handle.emulator.mode is Mode.CONFIG
            assert handle.emulator.hardware.uart.frame_ns == 3_559_028  # still paced
        port.write(encode(RunGetStatus()))
        assert answer(port.read(FRAME_SIZE)).result == Result.Error_Command_NotAvailable
        port.write(encode(EmergencyBegin()))
        assert answer(port.read(FRAME_SIZE)).result == Result.Ok


def test_cli_firmware_switch_and_control_rate() -> None:
    stock = config_from_args(build_parser().parse_args(["--pty"]))
    assert stock.firmware == "stock" and stock.control_hz == pytest.approx(1464.84375)
    fixed = config_from_args(build_parser().parse_args(
        ["--tcp", "127.0.0.1:0", "--firmware", "fixed", "--control-hz", "200"]))
    assert fixed.firmware == "fixed" and fixed.control_hz == 200.0
    with pytest.raises(ValueError, match="firmware"):
        EmulatorConfig(firmware="patched")  # type: ignore[arg-type]
