"""CommandArbiter and DriverSeat in virtual time: priorities, timeouts, limits, ramps, latch."""

from __future__ import annotations

import itertools
import math

import pytest

from p3dx_web.control.arbiter import REST, TELEOP, CommandArbiter, DriverSeat, SourceSpec
from p3dx_web.core.types import ZERO, Twist

TIMEOUT = 0.5


def make_arbiter(accel: float = 1000.0, angular_accel: float = 1000.0) -> CommandArbiter:
    """Teleop 10 > REST 5, 0.5 s timeouts, limits 0.75 m/s and 2 rad/s."""
    return CommandArbiter(
        {TELEOP: SourceSpec(10, TIMEOUT), REST: SourceSpec(5, TIMEOUT)},
        max_linear=0.75, max_angular=2.0,
        max_linear_accel=accel, max_angular_accel=angular_accel,
    )


def test_nothing_commanded_sends_nothing() -> None:
    arbiter = make_arbiter()
    assert arbiter.step(0.0) is None
    assert arbiter.output == ZERO


def test_single_source_drives_until_timeout_then_zero_once_then_holds() -> None:
    arbiter = make_arbiter()
    arbiter.command(REST, 0.3, 0.1, now=0.0)
    assert arbiter.step(0.0) == Twist(0.3, 0.1)
    assert arbiter.step(0.49) == Twist(0.3, 0.1)
    assert arbiter.step(0.51) == ZERO
    assert arbiter.output_source is None
    assert arbiter.step(0.53) is None
    assert arbiter.step(5.0) is None


def test_higher_priority_wins_and_lower_resumes_only_after_expiry() -> None:
    arbiter = make_arbiter()
    arbiter.command(REST, 0.2, 0.0, now=0.0)
    arbiter.command(TELEOP, -0.1, 0.5, now=0.1)
    assert arbiter.step(0.1) == Twist(-0.1, 0.5)
    arbiter.command(REST, 0.2, 0.0, now=0.4)  # renewed, but teleop is still live
    assert arbiter.step(0.5) == Twist(-0.1, 0.5)
    assert arbiter.active_source(0.59) == TELEOP
    assert arbiter.active_source(0.61) == REST  # teleop expired at 0.6, REST live to 0.9
    assert arbiter.step(0.61) == Twist(0.2, 0.0)
    assert arbiter.step(0.91) == ZERO


def test_commands_are_clamped_to_the_limits() -> None:
    arbiter = make_arbiter()
    assert arbiter.command(REST, 5.0, -9.0, now=0.0) == Twist(0.75, -2.0)
    assert arbiter.step(0.0) == Twist(0.75, -2.0)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_commands_are_refused_and_change_nothing(bad: float) -> None:
    arbiter = make_arbiter()
    arbiter.command(REST, 0.1, 0.0, now=0.0)
    with pytest.raises(ValueError):
        arbiter.command(REST, bad, 0.0, now=0.1)
    assert arbiter.step(0.1) == Twist(0.1, 0.0)


def test_unknown_source_is_refused() -> None:
    with pytest.raises(ValueError):
        make_arbiter().command("viser", 0.1, 0.0, now=0.0)


def test_speed_up_is_ramped_at_the_acceleration_limit() -> None:
    arbiter = make_arbiter(accel=1.0, angular_accel=3.0)
    arbiter.step(0.0)
    arbiter.command(TELEOP, 0.5, 1.0, now=0.0)
    outputs = []
    for i in range(1, 30):
        arbiter.command(TELEOP, 0.5, 1.0, now=i * 0.02)
        twist = arbiter.step(i * 0.02)
        assert twist is not None
        outputs.append(twist)
    steps = [b.linear - a.linear for a, b in itertools.pairwise(outputs)]
    assert max(steps) <= 1.0 * 0.02 + 1e-9
    assert outputs[0].linear == pytest.approx(0.02)
    assert outputs[4].angular == pytest.approx(0.3)
    assert outputs[-1] == Twist(0.5, 1.0)


def test_slowing_down_is_immediate_and_reversal_passes_through_zero() -> None:
    arbiter = make_arbiter(accel=1.0)
    arbiter.command(TELEOP, 0.5, 0.0, now=0.0)
    for i in range(40):
        arbiter.command(TELEOP, 0.5, 0.0, now=i * 0.02)
        arbiter.step(i * 0.02)
    assert arbiter.output.linear == pytest.approx(0.5)
    arbiter.command(TELEOP, 0.1, 0.0, now=0.8)
    assert arbiter.step(0.8) == Twist(0.1, 0.0)
    arbiter.command(TELEOP, -0.5, 0.0, now=0.82)
    reversed_twist = arbiter.step(0.82)
    assert reversed_twist is not None
    assert reversed_twist.linear == pytest.approx(-0.02)


def test_long_gap_ramps_no_more_than_the_cap() -> None:
    arbiter = make_arbiter(accel=1.0)
    arbiter.step(0.0)
    arbiter.command(REST, 0.7, 0.0, now=10.0)
    twist = arbiter.step(10.0)
    assert twist is not None
    assert twist.linear == pytest.approx(CommandArbiter.MAX_RAMP_DT * 1.0)


def test_clear_forces_zero_and_needs_a_new_command() -> None:
    """The e-stop latch is the safety model's; latching clears the arbiter (this)."""
    arbiter = make_arbiter()
    arbiter.command(TELEOP, 0.4, 0.0, now=0.0)
    assert arbiter.step(0.0) == Twist(0.4, 0.0)
    arbiter.clear()
    arbiter.mark_zero_pending()
    assert arbiter.step(0.02) == ZERO
    assert arbiter.active_source(0.03) is None
    assert arbiter.step(0.04) is None
    arbiter.command(TELEOP, 0.2, 0.0, now=0.06)
    assert arbiter.step(0.06) == Twist(0.2, 0.0)


def test_release_of_the_driving_source_sends_zero_at_once() -> None:
    arbiter = make_arbiter()
    arbiter.command(TELEOP, 0.4, 0.0, now=0.0)
    arbiter.step(0.0)
    arbiter.release(TELEOP)
    assert arbiter.step(0.01) == ZERO
    assert arbiter.step(0.02) is None


def test_clear_forgets_everything_and_mark_zero_pending_resends_zero() -> None:
    arbiter = make_arbiter()
    arbiter.command(REST, 0.4, 0.0, now=0.0)
    arbiter.step(0.0)
    arbiter.clear()
    arbiter.mark_zero_pending()
    assert arbiter.step(0.01) == ZERO
    assert arbiter.step(0.02) is None


def test_driver_seat_first_drives_second_watches_until_take_over() -> None:
    seat = DriverSeat()
    assert seat.join("a") is True
    assert seat.join("b") is False
    assert seat.driver == "a"
    assert seat.take_over("b") == "a"
    assert seat.driver == "b"
    assert seat.take_over("b") is None
    assert seat.leave("a") is False
    assert seat.leave("b") is True
    assert seat.driver is None
