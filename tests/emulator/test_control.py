"""The control loop in virtual time: closed-loop drive, odometry vs ground truth, the quirks."""

from __future__ import annotations

import math

import pytest

from emulator import Emulator, EmulatorConfig, Mode, load_profile
from emulator.control import Pid
from protocol import (
    ConfigPid,
    ConfigRobot,
    EmergencyBegin,
    EmergencyEnd,
    ModeChangeConfig,
    ModeChangeRun,
    PidConstants,
    Response,
    Result,
    RunGetStatus,
    RunSetVelocity,
    decode,
    encode,
    heading_from_orientation,
)
from protocol.messages import Message

from .conftest import drive_config, heading_turned

POLL_S = 0.1


def send(emulator: Emulator, message: Message) -> Response:
    """One request, one answer, in virtual time."""
    response = decode(emulator.feed(encode(message)))
    assert isinstance(response, Response)
    return response


def drive(emulator: Emulator, seconds: float) -> list[Response]:
    """Advance in POLL_S steps, polling status each step (the watchdog stays fed)."""
    statuses = []
    for _ in range(round(seconds / POLL_S)):
        assert emulator.advance(POLL_S) == b""
        statuses.append(send(emulator, RunGetStatus()))
    return statuses


def test_straight_drive_odometry_within_10_percent_of_ground_truth() -> None:
    emulator = drive_config()
    send(emulator, RunSetVelocity(0.3, 0.0))
    drive(emulator, 2.0)
    truth, odometry = emulator.ground_truth, emulator.odometry
    assert truth.x > 0.45  # it really moved: about 0.3 m/s for 2 s, less the start
    assert odometry.x == pytest.approx(truth.x, rel=0.10)
    assert abs(odometry.y) < 0.01 and abs(truth.y) < 0.01


def test_demo_gains_track_the_command_within_8_percent() -> None:
    emulator = drive_config()
    send(emulator, RunSetVelocity(0.3, 0.0))
    statuses = drive(emulator, 2.0)
    settled = [s.velocity_linear for s in statuses[-10:]]
    assert sum(settled) / len(settled) == pytest.approx(0.3, rel=0.08)
    assert all(abs(d) <= 3840 for d in emulator.duty)


def test_reaches_commanded_speed_within_a_few_hundred_ms() -> None:
    emulator = drive_config()
    send(emulator, RunSetVelocity(0.3, 0.0))
    emulator.advance(0.4)
    assert emulator.wheel_speeds[0] == pytest.approx(0.3, rel=0.1)


def test_status_ticks_and_millis_count_since_previous_status() -> None:
    emulator = drive_config()
    send(emulator, RunSetVelocity(0.3, 0.0))
    statuses = drive(emulator, 1.0)
    assert all(s.delta_millis == 100 for s in statuses)
    total_ticks = sum(s.ticks_left for s in statuses)
    cfg = emulator.config
    expected = emulator.body.encoder_position[0]
    assert total_ticks == pytest.approx(expected, abs=2)
    assert total_ticks / cfg.true_ticks_per_revolution * cfg.true_wheel_circumference_left == (
        pytest.approx(emulator.ground_truth.x, rel=0.01)
    )


def test_baseline_5_percent_off_drifts_heading_by_about_5_percent_in_a_turn() -> None:
    """Configured baseline 5 % larger than the true one: odometry turns 1/1.05 as far."""
    emulator = Emulator(EmulatorConfig(true_baseline=0.33))
    drive_config(emulator)
    robot = load_profile().robot
    send(emulator, ModeChangeConfig())
    wrong = ConfigRobot(0.33 * 1.05, robot.wheel_circumference_left,
                        robot.wheel_circumference_right, 19150, 19150)
    assert send(emulator, wrong).result == Result.Ok
    send(emulator, ModeChangeRun())
    send(emulator, RunSetVelocity(0.0, 1.5))
    truth, odo = [0.0], [0.0]
    while heading_turned(truth) < math.tau:
        drive(emulator, POLL_S)
        truth.append(emulator.ground_truth.theta)
        odo.append(emulator.odometry.theta)
    ratio = heading_turned(odo) / heading_turned(truth)
    assert ratio == pytest.approx(1 / 1.05, abs=0.01)


def test_orientation_sign_left_turn_gives_negative_orientation_y() -> None:
    emulator = drive_config()
    send(emulator, RunSetVelocity(0.2, 1.0))
    status = drive(emulator, 0.5)[-1]
    assert emulator.ground_truth.theta > 0.2  # CCW, a left turn
    assert status.orientation_y < 0  # −sin θ
    theta = heading_from_orientation(status.orientation_x, status.orientation_y)
    assert theta == pytest.approx(emulator.odometry.theta, abs=1e-6)
    assert theta == pytest.approx(emulator.ground_truth.theta, abs=0.05)
    assert status.velocity_angular > 0
    assert status.position_y > 0  # it curved to the left


def test_slow_turn_below_straight_threshold_never_rotates_odometry() -> None:
    """|θ_step| < 0.005 rad per tick is a translation: 0.3 rad/s at 100 Hz is 0.003 rad."""
    emulator = drive_config()
    send(emulator, RunSetVelocity(0.0, 0.3))
    drive(emulator, 2.0)
    assert emulator.ground_truth.theta > 0.4
    assert emulator.odometry.theta == 0.0


def test_setpoints_survive_config_and_drive_again_after_mode_change_run() -> None:
    emulator = drive_config()
    send(emulator, RunSetVelocity(0.3, 0.0))
    kept = emulator.setpoints
    assert send(emulator, ModeChangeConfig()).result == Result.Ok
    assert emulator.setpoints == kept
    emulator.advance(1.0)
    assert emulator.wheel_speeds[0] < 0.01  # motors stopped in Config
    assert send(emulator, ModeChangeRun()).result == Result.Ok
    drive(emulator, 0.5)
    assert emulator.wheel_speeds[0] > 0.2  # drives again with no new command


def test_setpoints_survive_emergency_and_drive_again_after_emergency_end() -> None:
    emulator = drive_config()
    send(emulator, RunSetVelocity(0.3, 0.0))
    drive(emulator, 0.5)
    send(emulator, EmergencyBegin())
    assert emulator.duty == (0, 0)
    emulator.advance(1.0)
    assert emulator.wheel_speeds[0] < 0.01
    assert emulator.setpoints[0] == pytest.approx(0.3)
    send(emulator, EmergencyEnd())
    assert emulator.mode is Mode.RUN
    drive(emulator, 0.5)
    assert emulator.wheel_speeds[0] > 0.2


def test_power_up_gains_do_not_move_the_robot() -> None:
    emulator = Emulator()
    send(emulator, ModeChangeRun())
    send(emulator, RunSetVelocity(0.5, 0.0))
    drive(emulator, 1.0)
    assert emulator.duty == (0, 0)
    assert emulator.ground_truth.x == 0.0


def test_outputs_are_clamped_to_pwm_period() -> None:
    emulator = Emulator()
    huge = PidConstants(1e9, 0.0, 0.0)
    send(emulator, ConfigPid(huge, huge, PidConstants(0, 0, 0)))
    send(emulator, ModeChangeRun())
    send(emulator, RunSetVelocity(1.0, 0.0))
    emulator.advance(0.05)
    assert emulator.duty == (3840, 3840)
    send(emulator, RunSetVelocity(-1.0, 0.0))
    emulator.advance(0.02)
    assert emulator.duty == (-3840, -3840)


def test_nan_velocity_commands_zero_duty_like_the_cortex_m7_cast() -> None:
    emulator = drive_config()
    assert send(emulator, RunSetVelocity(math.nan, 0.0)).result == Result.Ok
    emulator.advance(0.1)
    assert emulator.duty == (0, 0)


def test_integral_quirk_makes_the_integral_a_second_proportional_gain() -> None:
    integral_only = Pid(PidConstants(0.0, 1000.0, 0.0))
    assert [integral_only.update(0.5) for _ in range(5)] == [500] * 5
    assert integral_only.integral == 0.0
    proportional = Pid(PidConstants(1000.0, 0.0, 0.0))
    assert [proportional.update(0.5) for _ in range(5)] == [500] * 5


def test_pid_derivative_acts_on_the_change_of_error_per_tick() -> None:
    pid = Pid(PidConstants(0.0, 0.0, 100.0))
    assert [pid.update(e) for e in (1.0, 1.0, 3.0, 0.0)] == [100, 0, 200, -300]


def test_a_minute_of_driving_runs_in_virtual_time() -> None:
    """Virtual time: the whole minute is simulated (the speed itself is measured in bench)."""
    emulator = drive_config()
    send(emulator, RunSetVelocity(0.3, 0.5))
    drive(emulator, 60.0)
    assert emulator.now == pytest.approx(60.0, abs=1e-9)
    assert emulator.mode is Mode.RUN
