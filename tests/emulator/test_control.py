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
    heading_from_orientation,
)

from .conftest import drive_config, heading_turned, send

POLL_S = 0.1
SLOW_LOOP = EmulatorConfig(control_hz=100.0)
"""For tests about something else than the loop rate: 100 Hz, so 0.005 rad per tick is a turn."""


def drive(emulator: Emulator, seconds: float, poll: float = POLL_S) -> list[Response]:
    """Poll status every `poll` s of virtual time for seconds (the watchdog stays fed)."""
    statuses = []
    due = emulator.now
    for _ in range(round(seconds / poll)):
        due += poll
        assert emulator.advance(max(0.0, due - emulator.now)) == b""
        statuses.append(send(emulator, RunGetStatus()))
    return statuses


def true_speed(emulator: Emulator, seconds: float) -> float:
    """Mean true forward speed (m/s) over seconds of driving, polled at 10 Hz."""
    start = emulator.ground_truth.x
    began = emulator.now
    drive(emulator, seconds)
    return (emulator.ground_truth.x - start) / (emulator.now - began)


def test_straight_drive_odometry_within_10_percent_of_ground_truth() -> None:
    emulator = drive_config()
    send(emulator, RunSetVelocity(0.3, 0.0))
    drive(emulator, 2.0)
    truth, odometry = emulator.ground_truth, emulator.odometry
    assert truth.x > 0.45  # it really moved: about 0.3 m/s for 2 s, less the start
    assert odometry.x == pytest.approx(truth.x, rel=0.10)
    assert abs(odometry.y) < 0.01 and abs(truth.y) < 0.01


@pytest.mark.parametrize("speed", [0.1, 0.3, 0.6])
def test_demo_gains_track_the_command_within_3_percent_at_the_real_loop_rate(
    speed: float,
) -> None:
    """1465 Hz with millisecond-quantised wheel speeds: the demo gains still hold the command."""
    emulator = drive_config()
    assert emulator.config.control_hz == pytest.approx(1464.84375)
    send(emulator, RunSetVelocity(speed, 0.0))
    drive(emulator, 1.0)
    assert true_speed(emulator, 2.0) == pytest.approx(speed, rel=0.03)
    assert all(abs(d) <= 3840 for d in emulator.duty)


def test_demo_gains_turn_on_the_spot_at_the_commanded_rate() -> None:
    emulator = drive_config()
    send(emulator, RunSetVelocity(0.0, 1.5))
    drive(emulator, 1.0)
    truth = [emulator.ground_truth.theta]
    began = emulator.now
    for _ in range(20):
        drive(emulator, POLL_S)
        truth.append(emulator.ground_truth.theta)
    assert heading_turned(truth) / (emulator.now - began) == pytest.approx(1.5, rel=0.05)


def test_reaches_commanded_speed_within_a_few_hundred_ms() -> None:
    emulator = drive_config()
    send(emulator, RunSetVelocity(0.3, 0.0))
    emulator.advance(0.4)
    assert emulator.wheel_speeds[0] == pytest.approx(0.3, rel=0.1)


def test_wheel_speed_is_distance_over_whole_elapsed_milliseconds() -> None:
    """firmware.md item 3: about a third of the ticks see no millisecond pass and read 0; the
    rest divide one tick's distance (0.68 ms of driving) by 1 ms."""
    emulator = drive_config()
    send(emulator, RunSetVelocity(0.3, 0.0))
    drive(emulator, 1.0)
    readings = []
    for _ in range(3000):
        emulator.advance(1 / emulator.config.control_hz)
        readings.append(emulator.firmware.state.speeds[0])
    zeros = sum(1 for r in readings if r == 0.0) / len(readings)
    assert zeros == pytest.approx(1 - 65536 / 96000, abs=0.02)
    nonzero = [r for r in readings if r != 0.0]
    mean = sum(nonzero) / len(nonzero)
    assert mean == pytest.approx(emulator.wheel_speeds[0] * 65536 / 96000, rel=0.05)


def test_status_millis_count_since_previous_status_and_first_from_reset() -> None:
    """delta_millis is HAL ms between statuses; the first after power-up counts from reset (6).
    The HAL clock stops while the board answers (one tick at the end for all it missed)."""
    emulator = Emulator()
    emulator.advance(5.0)
    send(emulator, ModeChangeRun())
    emulator.advance(1.2)
    first = send(emulator, RunGetStatus())
    assert first.delta_millis == pytest.approx(6200, abs=10)  # from reset, not from Run
    read_at = emulator.hal_ms  # the status read the clock before its answer went out
    statuses = drive(emulator, 1.0)
    # 100 ms after the previous answer was out, 3.57 ms after that answer began: its
    # 3 or 4 SysTick interrupts ran as one
    assert statuses[0].delta_millis in (100, 101)
    assert read_at - (first.delta_millis + 0) <= 6200 + 10
    assert all(s.delta_millis in (97, 98, 99) for s in statuses[1:])
    assert emulator.hal_ms < emulator.uptime * 1000 - 20


def test_first_delta_millis_survives_mode_changes_and_wraps_at_16_bits() -> None:
    emulator = Emulator(SLOW_LOOP)
    emulator.advance(70.0)
    send(emulator, ModeChangeRun())
    send(emulator, EmergencyBegin())
    send(emulator, EmergencyEnd())
    hal_ms = emulator.hal_ms
    assert hal_ms < round(emulator.uptime * 1000)  # three answers cost it a few ms
    assert send(emulator, RunGetStatus()).delta_millis == hal_ms % 65536


def counted(emulator: Emulator, polls: int, poll: float) -> tuple[int, int, int]:
    """Poll polls + 1 statuses; (sum of ticks_left of the last polls, true left count between
    the first and the last, sum of the encoder's partial count at each status but the last)."""
    encoder = emulator.hardware.encoders[0]
    records, ticks = [], []
    due = emulator.now
    for _ in range(polls + 1):
        due += poll
        emulator.advance(due - emulator.now)
        records.append((emulator.body.encoder_count(0, encoder.edges_per_line),
                        encoder.get_count()))
        ticks.append(send(emulator, RunGetStatus()).ticks_left)
    true = records[-1][0] - records[0][0]
    return sum(ticks[1:]), true, sum(partial for _, partial in records[:-1])


def test_status_ticks_repeat_the_partial_count_since_the_last_control_tick() -> None:
    """firmware.md item 5: each status adds the encoder's count since the last tick without
    clearing it, and the next tick counts it again: the statuses over-count by those."""
    emulator = drive_config()
    send(emulator, RunSetVelocity(0.3, 0.0))
    drive(emulator, 1.0)
    total, true, partials = counted(emulator, 200, poll=0.02)
    assert partials > 0
    assert total == true + partials
    # ≈ poll rate / (2 × control rate) of the distance: 50 / 2930 = 1.7 %
    assert (total - true) / true == pytest.approx(50 / (2 * 1464.84), rel=0.35)


def test_status_ticks_on_the_fixed_firmware_add_up_to_the_true_count() -> None:
    emulator = drive_config(Emulator(EmulatorConfig(firmware="fixed")))
    send(emulator, RunSetVelocity(0.3, 0.0))
    drive(emulator, 1.0)
    total, true, partials = counted(emulator, 100, poll=0.02)
    assert partials > 0
    assert total == true


def test_board_pose_is_unaffected_by_the_repeated_ticks() -> None:
    emulator = drive_config()
    send(emulator, RunSetVelocity(0.3, 0.0))
    drive(emulator, 3.0, poll=0.02)
    assert emulator.odometry.x == pytest.approx(emulator.ground_truth.x, rel=0.005)


def test_baseline_5_percent_off_drifts_heading_by_about_5_percent_in_a_turn() -> None:
    """Configured baseline 5 % larger than the true one: odometry turns 1/1.05 as far."""
    emulator = Emulator(SLOW_LOOP)
    robot = load_profile().robot
    wrong = ConfigRobot(0.33 * 1.05, robot.wheel_circumference_left,
                        robot.wheel_circumference_right, robot.ticks_per_revolution_left,
                        robot.ticks_per_revolution_right)
    drive_config(emulator, robot=wrong)
    send(emulator, RunSetVelocity(0.0, 1.5))
    truth, odo = [0.0], [0.0]
    while heading_turned(truth) < math.tau:
        drive(emulator, POLL_S)
        truth.append(emulator.ground_truth.theta)
        odo.append(emulator.odometry.theta)
    ratio = heading_turned(odo) / heading_turned(truth)
    assert ratio == pytest.approx(1 / 1.05, abs=0.01)


def test_orientation_sign_left_turn_gives_negative_orientation_y() -> None:
    emulator = drive_config(Emulator(SLOW_LOOP))
    send(emulator, RunSetVelocity(0.2, 1.0))
    status = drive(emulator, 0.5)[-1]
    assert emulator.ground_truth.theta > 0.2  # CCW, a left turn
    assert status.orientation_y < 0  # −sin θ
    theta = heading_from_orientation(status.orientation_x, status.orientation_y)
    assert theta == pytest.approx(emulator.odometry.theta, abs=0.015)  # one tick later
    assert theta == pytest.approx(emulator.ground_truth.theta, abs=0.05)
    assert status.velocity_angular > 0
    assert status.position_y > 0  # it curved to the left


def test_turns_below_7_rad_per_s_never_rotate_the_boards_heading() -> None:
    """|θ_step| < 0.005 rad per tick is a translation: at 1465 Hz that is any turn slower
    than about 7.3 rad/s (3 rad/s is 0.002 rad per tick), firmware.md item 3, as long as
    no answer stalls the loop (see test_stall for the merged tick after an answer)."""
    emulator = drive_config()
    send(emulator, RunSetVelocity(0.0, 3.0))
    emulator.advance(1.0)  # no request meanwhile: every tick on time
    assert emulator.ground_truth.theta > 0.4 or emulator.ground_truth.theta < -0.4
    assert emulator.odometry.theta == 0.0


def test_run_to_config_leaves_the_wheels_dead_until_a_power_cycle() -> None:
    """firmware.md item 1: Error_Hal, still Run; SetVelocity answers Ok while nothing moves and
    the counts stay frozen; Emergency_Begin/End do not bring the motors back; a reset does."""
    emulator = drive_config()
    send(emulator, RunSetVelocity(0.3, 0.0))
    drive(emulator, 1.0)
    assert send(emulator, ModeChangeConfig()).result == Result.Error_Hal
    assert emulator.mode is Mode.RUN
    emulator.advance(1.0)
    assert emulator.wheel_speeds[0] < 0.01
    stopped_at = emulator.ground_truth.x
    for command in (RunSetVelocity(0.5, 0.0), EmergencyBegin(), EmergencyEnd(),
                    RunSetVelocity(0.5, 0.0)):
        assert send(emulator, command).result == Result.Ok
    statuses = drive(emulator, 1.0)
    assert emulator.mode is Mode.RUN
    assert all(s.result == Result.Ok and s.ticks_left == s.ticks_right == 0 for s in statuses)
    assert len({(s.position_x, s.orientation_x) for s in statuses}) == 1  # pose frozen
    assert emulator.ground_truth.x == pytest.approx(stopped_at, abs=1e-4)
    assert emulator.duty == (0, 0)
    emulator.power_cycle()
    assert emulator.mode is Mode.CONFIG
    assert emulator.ground_truth.x == pytest.approx(stopped_at, abs=1e-4)  # it stays there
    drive_config(emulator)
    send(emulator, RunSetVelocity(0.3, 0.0))
    drive(emulator, 1.0)
    assert emulator.wheel_speeds[0] > 0.2


def test_fixed_firmware_setpoints_survive_config_and_drive_again_after_mode_change_run() -> None:
    emulator = drive_config(Emulator(EmulatorConfig(firmware="fixed")))
    send(emulator, RunSetVelocity(0.3, 0.0))
    kept = emulator.setpoints
    assert send(emulator, ModeChangeConfig()).result == Result.Ok
    assert emulator.mode is Mode.CONFIG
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
    emulator = drive_config(Emulator(SLOW_LOOP))
    start = emulator.now
    send(emulator, RunSetVelocity(0.3, 0.5))
    drive(emulator, 60.0)
    assert emulator.now == pytest.approx(start + 60.0, abs=0.01)
    assert emulator.mode is Mode.RUN
