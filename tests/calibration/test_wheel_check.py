"""The wheel check against drives simulated here: the ×2/×4 mismatch either way, or none."""

from __future__ import annotations

import math

import pytest

from p3dx_web.calibration.wheel_check import arc_of, check
from p3dx_web.odometry.reckoner import Geometry

C = 0.6126105674500097
LINES = 19150


def drive(real_left: float, real_right: float, baseline: float) -> tuple[float, float]:
    """Where a robot ends whose wheels really rolled these distances at a constant ratio."""
    turn = (real_right - real_left) / baseline
    length = (real_left + real_right) / 2
    if abs(turn) < 1e-12:
        return (length, 0.0)
    radius = length / turn
    return (radius * math.sin(turn), radius * (1 - math.cos(turn)))


def test_arc_of_inverts_a_constant_curvature_drive() -> None:
    end = drive(2.0, 1.0, 0.3465)
    turn, length = arc_of(*end)
    assert turn == pytest.approx(-1.0 / 0.3465)
    assert length == pytest.approx(1.5)


@pytest.mark.parametrize("wrong", ["left", "right"])
def test_a_wheel_set_as_the_other_encoder_mode_is_found_and_set(wrong: str) -> None:
    """Left set ×4 (it counts ×2: the board drives it twice as far), or right set ×2."""
    true_baseline = 0.3465
    if wrong == "left":  # the board sees the left wheel at half its speed
        configured = Geometry(0.33, C, C, 4 * LINES, 4 * LINES)
        real_left, real_right = 2.0, 1.0
    else:  # right set ×2 but counting ×4: the board sees it at twice its speed
        configured = Geometry(0.33, C, C, 2 * LINES, 2 * LINES)
        real_left, real_right = 1.0, 0.5
    ticks = (real_left / C * 2 * LINES, real_right / C * 4 * LINES)
    verdict = check(ticks, drive(real_left, real_right, true_baseline), configured, 1.0)
    assert verdict.mismatch
    bad = verdict.left if wrong == "left" else verdict.right
    good = verdict.right if wrong == "left" else verdict.left
    assert bad.mode_mismatch and not good.mode_mismatch
    assert bad.suggested == (2 * LINES if wrong == "left" else 4 * LINES)
    assert good.suggested == good.configured
    assert f"ticks_per_revolution_{wrong} = {bad.suggested}" in verdict.advice()


def test_right_settings_pass_and_leave_the_rest_to_umbmark() -> None:
    configured = Geometry(0.33, C, C, 2 * LINES, 4 * LINES)
    ticks = (1.0 / C * 2 * LINES, 1.01 / (C * 1.01) * 4 * LINES)  # right wheel 1 % larger
    verdict = check(ticks, drive(1.0, 1.01, 0.3465), configured, 1.0)
    assert not verdict.mismatch
    assert verdict.left.ratio == pytest.approx(1.0, abs=0.02)
    assert verdict.right.ratio == pytest.approx(0.99, abs=0.02)
    assert "squares" in verdict.advice()


@pytest.mark.parametrize("end, ticks", [
    ((0.0, 0.0), (1000.0, 1000.0)),       # never moved: a typo
    ((50.0, 0.0), (1000.0, 1000.0)),      # fifty times too far
    ((-1.0, 0.0), (1000.0, 1000.0)),      # behind the start
    ((math.nan, 0.0), (1000.0, 1000.0)),
    ((1.0, 0.0), (0.0, 125000.0)),        # the left encoder counted nothing
    ((1.0, 0.0), (1.5 * 2 * LINES / C, 4 * LINES / C)),  # 1.5 ×: neither right nor ×2
])
def test_silly_input_is_refused(end: tuple[float, float], ticks: tuple[float, float]) -> None:
    with pytest.raises(ValueError):
        check(ticks, end, Geometry(0.33, C, C, 2 * LINES, 4 * LINES), 1.0)
