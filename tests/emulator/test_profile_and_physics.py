"""The demo profile, EmulatorConfig validation, and the physics: slip noise, true geometry."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest

from emulator import DEMO_PROFILE_PATH, Emulator, EmulatorConfig, load_profile
from emulator.physics import Pose, body_step, wheel_step
from protocol import ConfigRobot, RunGetStatus, RunSetVelocity

from .conftest import drive_config, send


def test_demo_profile_has_gains_that_move_the_robot() -> None:
    assert DEMO_PROFILE_PATH.name == "demo.toml" and DEMO_PROFILE_PATH.exists()
    profile = load_profile()
    assert profile.pid.left.proportional + profile.pid.left.integral >= 1000
    assert profile.robot.baseline == pytest.approx(EmulatorConfig().true_baseline)
    assert profile.led.update_period > 0


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("[pid]\n", r"\[robot\]"),
        (DEMO_PROFILE_PATH.read_text().replace("[pid.left]", "[pid.lfet]"), r"\[pid.left\]"),
        (DEMO_PROFILE_PATH.read_text().replace("baseline", "base_line"), r"\[robot\]"),
    ],
)
def test_bad_profiles_are_refused_with_the_table_named(
    tmp_path: Path, text: str, match: str
) -> None:
    path = tmp_path / "profile.toml"
    path.write_text(text)
    with pytest.raises(ValueError, match=match):
        load_profile(path)


@pytest.mark.parametrize(
    "values",
    [
        {"true_baseline": 0.0},
        {"control_hz": -100.0},
        {"motor_time_constant": math.nan},
        {"watchdog_ms": 0},
        {"slip_noise": -0.1},
        {"battery_empty_v": 13.0},
    ],
)
def test_impossible_configs_are_refused(values: dict[str, float]) -> None:
    with pytest.raises(ValueError, match="EmulatorConfig"):
        EmulatorConfig.from_mapping(values)


def test_unknown_config_fields_are_refused() -> None:
    with pytest.raises(ValueError, match="unknown EmulatorConfig fields: wheelbase"):
        EmulatorConfig.from_mapping({"wheelbase": 0.3})


def test_wheel_step_settles_at_top_speed_times_duty() -> None:
    config = EmulatorConfig(max_acceleration=1e9)
    speed, rolled = wheel_step(0.0, 3840, 1.0, config, 10.0)
    assert speed == pytest.approx(config.top_speed)
    assert rolled == pytest.approx(config.top_speed * (10.0 - config.motor_time_constant), rel=1e-6)


def test_body_step_quarter_circle() -> None:
    baseline = 0.4
    radius = 1.0  # centre of the robot on a 1 m circle, turning left
    arc = math.pi / 2
    pose = body_step(Pose(0, 0, 0), (radius - baseline / 2) * arc, (radius + baseline / 2) * arc,
                     baseline)
    assert (pose.x, pose.y, pose.theta) == pytest.approx((1.0, 1.0, math.pi / 2))


def drive_with(config: EmulatorConfig, robot: ConfigRobot | None = None,
               seconds: float = 3.0) -> Emulator:
    """Drive the demo profile (or another geometry) straight at 0.3 m/s for seconds."""
    emulator = drive_config(Emulator(config), robot=robot)
    send(emulator, RunSetVelocity(0.3, 0.0))
    for _ in range(round(seconds * 10)):
        emulator.advance(0.1)
        send(emulator, RunGetStatus())
    return emulator


def test_slip_noise_is_seeded_and_moves_truth_away_from_odometry() -> None:
    one = drive_with(EmulatorConfig(slip_noise=0.05, seed=11))
    two = drive_with(EmulatorConfig(slip_noise=0.05, seed=11))
    other = drive_with(EmulatorConfig(slip_noise=0.05, seed=12))
    assert one.ground_truth == two.ground_truth != other.ground_truth
    assert one.odometry == two.odometry
    assert one.ground_truth.y != pytest.approx(one.odometry.y, abs=1e-6)


def test_true_wheel_differing_from_configured_makes_odometry_overestimate() -> None:
    """True wheels 0.195 m, host configures 0.2 m: odometry reads 0.2/0.195 of the true path."""
    robot = load_profile().robot
    wrong = dataclasses.replace(robot, wheel_circumference_left=0.2 * math.pi,
                                wheel_circumference_right=0.2 * math.pi)
    emulator = drive_with(EmulatorConfig(), robot=wrong, seconds=2.0)
    ratio = emulator.odometry.x / emulator.ground_truth.x
    assert ratio == pytest.approx(0.2 / 0.195, rel=0.005)


def test_right_encoder_counts_twice_the_left_per_revolution() -> None:
    """firmware.md item 14: TIM2 (left) decodes ×2, TIM3 (right) ×4: 38300 and 76600 counts
    per revolution of a 500-line × 38.3:1 wheel."""
    emulator = drive_with(EmulatorConfig(), seconds=2.0)
    left, right = emulator.hardware.encoders
    assert (left.edges_per_line, right.edges_per_line) == (2, 4)
    revolutions = [p / 19150 for p in emulator.body.encoder_position]
    assert revolutions[0] == pytest.approx(revolutions[1], rel=0.01)  # it drove straight
    profile = load_profile().robot
    assert (profile.ticks_per_revolution_left, profile.ticks_per_revolution_right) == (
        38300, 76600)
    fixed = Emulator(EmulatorConfig(firmware="fixed")).hardware.encoders
    assert (fixed[0].edges_per_line, fixed[1].edges_per_line) == (4, 4)


def test_equal_ticks_per_revolution_cannot_both_be_right() -> None:
    """With the same setting for both wheels the board sees the right wheel go twice as far:
    it slows the right wheel down and the robot, told to go straight, curves to the right."""
    good = drive_with(EmulatorConfig(), seconds=2.0)
    assert abs(good.ground_truth.theta) < 0.02 and good.ground_truth.x > 0.5
    equal = dataclasses.replace(load_profile().robot, ticks_per_revolution_left=76600)
    bad = drive_with(EmulatorConfig(), robot=equal, seconds=2.0)
    assert bad.ground_truth.theta < -0.5  # clockwise
    assert bad.wheel_speeds[0] > 1.2 * bad.wheel_speeds[1]  # 0.39 against 0.30 m/s
