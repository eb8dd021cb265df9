"""UMBmark's estimator against squares simulated here with known errors (both signs, both ways).

The simulation is this file's own: a robot whose true baseline and wheel sizes differ from
the geometry its odometry uses drives four sides and four corners, each ended when the
odometry says so; the error is true end − odometry end (the odometry believes it closed).
"""

from __future__ import annotations

import math
import random

import pytest

from p3dx_web.calibration.umbmark import Geometry, estimate, run_error

CONFIGURED = Geometry(0.33, 0.2 * math.pi, 0.2 * math.pi)


def drive_square(side: float, direction: int, true: Geometry, odo: Geometry,
                 steps: int = 400) -> tuple[float, float]:
    """True end position of a square the odometry closes exactly (direction +1 CCW, −1 CW)."""
    x = y = th = 0.0

    def move(rev_left: float, rev_right: float) -> None:
        nonlocal x, y, th
        for _ in range(steps):
            dl = rev_left / steps * true.circumference_left
            dr = rev_right / steps * true.circumference_right
            dth = (dr - dl) / true.baseline
            d = (dl + dr) / 2
            x += d * math.cos(th + dth / 2)
            y += d * math.sin(th + dth / 2)
            th += dth

    for _ in range(4):
        # a side: equal odometry distance on both wheels, `side` long by the odometry
        move(side / odo.circumference_left, side / odo.circumference_right)
        # a corner in place: the odometry's heading changes by ±90°
        arc = odo.baseline * math.pi / 4  # each wheel's odometry distance for a 90° turn
        sign = float(direction)
        move(-sign * arc / odo.circumference_left, sign * arc / odo.circumference_right)
    return run_error((x, y), (0.0, 0.0))


@pytest.mark.parametrize("baseline_scale", [1.05, 0.97, 1.0])
@pytest.mark.parametrize("right_scale", [1.01, 0.99, 1.0])
def test_recovers_baseline_and_wheel_ratio_for_known_errors(baseline_scale: float,
                                                            right_scale: float) -> None:
    """E_d = D_R/D_L = right_scale with the average wheel right (the paper's assumption)."""
    mean = CONFIGURED.circumference_left
    true = Geometry(CONFIGURED.baseline * baseline_scale, mean * 2 / (1 + right_scale),
                    mean * 2 * right_scale / (1 + right_scale))
    side = 2.0
    cw = [drive_square(side, -1, true, CONFIGURED)]
    ccw = [drive_square(side, +1, true, CONFIGURED)]
    result = estimate(side, cw, ccw, CONFIGURED)
    assert result.e_b == pytest.approx(baseline_scale, abs=0.004)
    assert result.e_d == pytest.approx(right_scale, abs=0.002)
    if baseline_scale > 1:
        assert result.alpha > 0  # under-turning: the baseline is larger than configured
    if right_scale > 1:
        assert result.beta > 0  # curving left: the right wheel is larger


def test_the_corrected_geometry_shrinks_the_error_tenfold() -> None:
    true = Geometry(CONFIGURED.baseline * 1.05, CONFIGURED.circumference_left,
                    CONFIGURED.circumference_right * 1.01)
    rng = random.Random(3)

    def runs(odo: Geometry, direction: int) -> list[tuple[float, float]]:
        return [(ex + rng.gauss(0, 0.002), ey + rng.gauss(0, 0.002))
                for ex, ey in [drive_square(2.0, direction, true, odo)] * 5]

    before = estimate(2.0, runs(CONFIGURED, -1), runs(CONFIGURED, 1), CONFIGURED)
    fixed = before.corrected
    after = estimate(2.0, runs(fixed, -1), runs(fixed, 1), fixed)
    assert after.e_max_syst <= before.e_max_syst / 10
    mean_before = (CONFIGURED.circumference_left + CONFIGURED.circumference_right) / 2
    mean_after = (fixed.circumference_left + fixed.circumference_right) / 2
    assert mean_after == pytest.approx(mean_before, rel=1e-3)  # the average wheel is kept


def test_no_error_gives_no_correction() -> None:
    result = estimate(2.0, [(0.0, 0.0)], [(0.0, 0.0)], CONFIGURED)
    assert (result.e_d, result.e_b, result.e_max_syst) == (1.0, 1.0, 0.0)
    assert result.corrected == CONFIGURED


@pytest.mark.parametrize("cw, ccw, side", [
    ([], [(0.0, 0.0)], 2.0),
    ([(math.nan, 0.0)], [(0.0, 0.0)], 2.0),
    ([(0.0, 0.0)], [(0.0, 0.0)], 0.0),
    ([(50.0, 0.0)], [(50.0, 0.0)], 2.0),
])
def test_silly_input_is_refused(cw: list[tuple[float, float]], ccw: list[tuple[float, float]],
                                side: float) -> None:
    with pytest.raises(ValueError):
        estimate(side, cw, ccw, CONFIGURED)
