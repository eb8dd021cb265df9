"""Every row of firmware.md's mode tables, through feed() in virtual time, a real pty and TCP."""

from __future__ import annotations

import math

import pytest

from emulator import Emulator, Mode
from protocol import (
    ConfigLed,
    ConfigPid,
    ConfigRobot,
    EmergencyBegin,
    EmergencyEnd,
    Message,
    ModeChangeConfig,
    ModeChangeRun,
    PidConstants,
    Result,
    RunGetStatus,
    RunSetVelocity,
)

from .conftest import Board, VirtualBoard, raw_frame, snapshot

GAINS = ConfigPid(PidConstants(1, 2, 3), PidConstants(4, 5, 6), PidConstants(7, 8, 9))
ROBOT = ConfigRobot(0.35, 0.61, 0.62, 19000, 19100)
LED = ConfigLed(11.0, 12.0, 0.1, 100)
NOT_AVAILABLE = Result.Error_Command_NotAvailable
NOT_RECOGNIZED = Result.Error_Command_NotRecognized
UNKNOWN_TYPES = [0, 1, 11, 12, 128, 255]


def enter(board: Board, mode: Mode) -> None:
    """Bring a fresh board into mode (Emergency: from Run)."""
    if mode in (Mode.RUN, Mode.EMERGENCY):
        board.ok(ModeChangeRun())
    if mode is Mode.EMERGENCY:
        board.ok(EmergencyBegin())
    assert board.emulator.mode is mode


# --- Config mode ---------------------------------------------------------------------------


def test_power_up_is_config_with_firmware_defaults(board: Board) -> None:
    state = board.emulator.firmware.state
    assert board.emulator.mode is Mode.CONFIG
    assert state.robot == ConfigRobot(0.3, 0.2 * math.pi, 0.2 * math.pi, 19150, 19150)
    assert state.led == ConfigLed(11.5, 12.5, 0.05, 200)
    assert all(p.gains == PidConstants(0.1, 0.1, 0.1) for p in board.emulator.firmware.pids)


def test_config_mode_change_run_starts_everything(board: Board) -> None:
    assert board.request(ModeChangeRun()).result == Result.Ok
    emu = board.emulator
    assert emu.mode is Mode.RUN
    assert emu.firmware.state.control_running
    assert all(m.enabled for m in emu.hardware.motors)
    assert all(e.running for e in emu.hardware.encoders)
    assert emu.duty == (0, 0)
    assert emu.led_state != "off"


def test_config_robot_stores_all_five(board: Board) -> None:
    assert board.request(ROBOT).result == Result.Ok
    stored = board.emulator.firmware.state.robot
    floats = (stored.baseline, stored.wheel_circumference_left, stored.wheel_circumference_right)
    assert floats == pytest.approx((0.35, 0.61, 0.62), rel=1e-6)  # float32 on the wire
    assert (stored.ticks_per_revolution_left, stored.ticks_per_revolution_right) == (19000, 19100)


@pytest.mark.parametrize(
    ("robot", "code"),
    [
        (ConfigRobot(0.0, 0.6, 0.6, 1, 1), 17),
        (ConfigRobot(-0.3, 0.6, 0.6, 1, 1), 17),
        (ConfigRobot(math.nan, 0.6, 0.6, 1, 1), 17),
        (ConfigRobot(0.0, 0.0, 0.0, 0, 0), 17),  # baseline is checked first
        (ConfigRobot(0.3, 0.0, 0.6, 1, 1), 18),
        (ConfigRobot(0.3, 0.6, -0.6, 1, 1), 18),
        (ConfigRobot(0.3, 0.6, math.nan, 0, 0), 18),  # circumferences before ticks
        (ConfigRobot(0.3, 0.6, 0.6, 0, 1), 19),
        (ConfigRobot(0.3, 0.6, 0.6, 1, 0), 19),
    ],
)
def test_config_robot_validation_stores_nothing(
    board: Board, robot: ConfigRobot, code: int
) -> None:
    before = snapshot(board.emulator)
    assert board.request(robot).result == code
    assert snapshot(board.emulator) == before


def test_config_pid_stores_three_triples_unchecked(board: Board) -> None:
    assert board.request(GAINS).result == Result.Ok
    assert [p.gains for p in board.emulator.firmware.pids] == [GAINS.left, GAINS.right, GAINS.cross]
    weird = ConfigPid(PidConstants(-1, math.inf, 0), GAINS.right, GAINS.cross)
    assert board.request(weird).result == Result.Ok
    assert board.emulator.firmware.pids[0].gains.integral == math.inf


def test_config_led_stores_and_checks_period(board: Board) -> None:
    assert board.request(LED).result == Result.Ok
    assert board.emulator.firmware.state.led.update_period == 100
    before = snapshot(board.emulator)
    assert board.request(ConfigLed(1.0, 2.0, 0.1, 0)).result == 20
    assert snapshot(board.emulator) == before


def test_config_emergency_begin_remembers_config(board: Board) -> None:
    assert board.request(EmergencyBegin()).result == Result.Ok
    assert board.emulator.mode is Mode.EMERGENCY
    assert board.request(EmergencyEnd()).result == Result.Ok
    assert board.emulator.mode is Mode.CONFIG
    assert not board.emulator.firmware.state.control_running


@pytest.mark.parametrize(
    "message", [EmergencyEnd(), ModeChangeConfig(), RunGetStatus(), RunSetVelocity(0.5, 0.1)]
)
def test_config_not_available(board: Board, message: Message) -> None:
    before = snapshot(board.emulator)
    response = board.request(message)
    assert response.result == NOT_AVAILABLE
    assert (response.position_x, response.ticks_left, response.delta_millis) == (0.0, 0, 0)
    assert snapshot(board.emulator) == before


@pytest.mark.parametrize("mode", [Mode.CONFIG, Mode.RUN])
@pytest.mark.parametrize("type_id", UNKNOWN_TYPES)
def test_unknown_types_not_recognized(board: Board, mode: Mode, type_id: int) -> None:
    enter(board, mode)
    before = snapshot(board.emulator)
    (frame,) = board.send(raw_frame(type_id), 1)
    assert frame[39] == NOT_RECOGNIZED
    assert snapshot(board.emulator) == before


# --- Run mode ------------------------------------------------------------------------------


def test_run_set_velocity_sets_wheel_setpoints_and_answers_status(board: Board) -> None:
    board.ok(ROBOT)
    enter(board, Mode.RUN)
    board.wait(0.01)  # a few control ticks: the pose matrix is filled in (item 8)
    response = board.request(RunSetVelocity(0.5, 1.0))
    assert response.result == Result.Ok
    assert response.orientation_x == 1.0  # a full status
    left, right = board.emulator.setpoints
    assert left == pytest.approx(0.5 - 0.35 / 2, rel=1e-6)
    assert right == pytest.approx(0.5 + 0.35 / 2, rel=1e-6)
    assert board.emulator.firmware.state.cross_setpoint == pytest.approx(left - right, rel=1e-6)


def test_run_get_status_answers_ok_status(board: Board) -> None:
    enter(board, Mode.RUN)
    board.wait(0.01)
    response = board.request(RunGetStatus())
    assert response.result == Result.Ok
    assert (response.orientation_x, response.orientation_y) == (1.0, 0.0)


def test_run_mode_change_config_fails_with_error_hal_leaving_run_with_motors_off(
    board: Board,
) -> None:
    """firmware.md item 1: the LED de-init's inverted check; encoders and motors already off."""
    enter(board, Mode.RUN)
    assert board.request(ModeChangeConfig()).result == Result.Error_Hal
    emu = board.emulator
    assert emu.mode is Mode.RUN
    assert emu.firmware.state.control_running  # TIM6 is never stopped
    assert not any(m.enabled for m in emu.hardware.motors)
    assert not any(e.running for e in emu.hardware.encoders)
    assert emu.led_state == "off"
    assert board.request(ModeChangeConfig()).result == Result.Error_Hal  # every time
    assert board.request(ROBOT).result == NOT_AVAILABLE  # still Run: no configuring
    assert board.request(RunGetStatus()).result == Result.Ok


def test_run_emergency_begin_remembers_run(board: Board) -> None:
    enter(board, Mode.RUN)
    assert board.request(EmergencyBegin()).result == Result.Ok
    assert board.emulator.mode is Mode.EMERGENCY
    assert not any(m.enabled for m in board.emulator.hardware.motors)
    assert board.request(EmergencyEnd()).result == Result.Ok
    assert board.emulator.mode is Mode.RUN
    assert all(m.enabled for m in board.emulator.hardware.motors)


@pytest.mark.parametrize("message", [EmergencyEnd(), ModeChangeRun(), ROBOT, GAINS, LED])
def test_run_not_available(board: Board, message: Message) -> None:
    enter(board, Mode.RUN)
    before = snapshot(board.emulator)
    assert board.request(message).result == NOT_AVAILABLE
    assert snapshot(board.emulator) == before


# --- Emergency mode ------------------------------------------------------------------------

ALL_OTHER = [
    ModeChangeConfig(), ModeChangeRun(), ROBOT, GAINS, LED, RunGetStatus(),
    RunSetVelocity(0.2, 0.0), EmergencyBegin(),
]


@pytest.mark.parametrize("message", ALL_OTHER)
def test_emergency_not_available(board: Board, message: Message) -> None:
    enter(board, Mode.EMERGENCY)
    before = snapshot(board.emulator)
    assert board.request(message).result == NOT_AVAILABLE
    assert snapshot(board.emulator) == before


@pytest.mark.parametrize("type_id", UNKNOWN_TYPES)
def test_emergency_unknown_types_not_available(board: Board, type_id: int) -> None:
    enter(board, Mode.EMERGENCY)
    (frame,) = board.send(raw_frame(type_id), 1)
    assert frame[39] == NOT_AVAILABLE
    assert board.emulator.mode is Mode.EMERGENCY


def test_emergency_entered_twice_changes_nothing(emulator: Emulator) -> None:
    board = VirtualBoard(emulator)
    enter(board, Mode.EMERGENCY)
    emulator.advance(1.0)
    emulator.press_user_button()  # a second entry, by the button
    emulator.advance(1.0)
    assert emulator.firmware.state.previous_mode is Mode.RUN
    assert board.request(EmergencyEnd()).result == Result.Ok
    assert emulator.mode is Mode.RUN
