"""The host's dead reckoner, pure: fed from a board model written from firmware.md alone."""

from __future__ import annotations

import json
import math
import random
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from p3dx_web.odometry.reckoner import DeadReckoner, ErrorModel, Geometry, wrap_angle
from protocol import Response
from tests.web.tick_board import TICK, TickBoard

B = 0.33
GEOMETRY = Geometry(B, TICK * 19150, TICK * 19150, 19150, 19150)


def drive(board: TickBoard, reckoner: DeadReckoner, v: float, w: float, seconds: float,
          *, drop: float = 0.0, seed: int = 7) -> list[DeadReckoner]:
    """Drive at body velocity (v, w); feed every answer (drop a share, flagged as lost)."""
    rng = random.Random(seed)
    lost = 0
    for answer, stamp in board.run(v - w * B / 2, v + w * B / 2, seconds):
        if drop and rng.random() < drop:
            lost += 1
            continue
        reckoner.feed(answer, stamp, lost=lost)
        lost = 0
    return [reckoner]


def fresh(**kwargs: object) -> tuple[TickBoard, DeadReckoner]:
    board = TickBoard(**kwargs)  # type: ignore[arg-type]
    reckoner = DeadReckoner(GEOMETRY, control_hz=board.control_hz)
    answer, stamp = board.run(0, 0, 0.03)[0]
    reckoner.feed(answer, stamp)  # the origin
    return board, reckoner


def errors(board: TickBoard, reckoner: DeadReckoner) -> tuple[float, float]:
    x, y, theta = board.read_truth
    return math.hypot(reckoner.x - x, reckoner.y - y), abs(reckoner.theta_unwrapped - theta)


def test_straight_line() -> None:
    board, reckoner = fresh()
    drive(board, reckoner, 0.3, 0.0, 10.0)
    position, heading = errors(board, reckoner)
    assert board.truth[0] == pytest.approx(3.0, abs=0.02)
    assert position < 0.005 and heading < 1e-3
    assert reckoner.linear == pytest.approx(0.3, rel=0.1)
    assert reckoner.angular == pytest.approx(0.0, abs=0.01)


def test_arc() -> None:
    board, reckoner = fresh()
    drive(board, reckoner, 0.3, 0.3, 10.0)
    position, heading = errors(board, reckoner)
    assert position < 0.01 and heading < 0.005
    assert reckoner.theta == pytest.approx(3.0, abs=0.01)
    assert board.board[2] == 0.0, "the board's heading misses a slow turn entirely"


def test_spin_in_place() -> None:
    board, reckoner = fresh()
    drive(board, reckoner, 0.0, 0.5, 4 * math.pi)  # one full turn
    position, heading = errors(board, reckoner)
    assert position < 0.002 and heading < 0.005
    assert reckoner.theta_unwrapped == pytest.approx(2 * math.pi, abs=0.01)
    assert abs(reckoner.theta) < 0.01


def test_reverse() -> None:
    board, reckoner = fresh()
    drive(board, reckoner, -0.2, 0.0, 5.0)
    assert reckoner.x == pytest.approx(-1.0, abs=0.01)
    assert errors(board, reckoner)[0] < 0.005
    assert reckoner.linear == pytest.approx(-0.2, rel=0.1)


def test_full_circle_closes_on_itself() -> None:
    board, reckoner = fresh()
    drive(board, reckoner, 0.3, 0.3, 2 * math.pi / 0.3)
    assert math.hypot(board.truth[0], board.truth[1]) < 0.01
    assert math.hypot(reckoner.x, reckoner.y) < 0.015
    assert reckoner.theta_unwrapped == pytest.approx(2 * math.pi, abs=0.01)


def test_heading_wraps_to_minus_pi_exclusive() -> None:
    assert wrap_angle(-math.pi) == math.pi
    assert wrap_angle(3 * math.pi) == pytest.approx(math.pi)
    board, reckoner = fresh()
    drive(board, reckoner, 0.0, -1.0, 10.0)
    assert -math.pi < reckoner.theta <= math.pi
    assert reckoner.theta_unwrapped == pytest.approx(-10.0, abs=0.05)
    assert reckoner.theta == pytest.approx(wrap_angle(reckoner.theta_unwrapped))


def test_delta_millis_wrap_uses_the_stamps() -> None:
    reckoner = DeadReckoner(GEOMETRY)
    reckoner.feed(Response(delta_millis=20), 100.0)
    ticks = round(0.7 / TICK)  # 0.7 m in 70 s: 0.01 m/s
    reckoner.feed(Response(ticks_left=ticks, ticks_right=ticks, delta_millis=70000 & 0xFFFF),
                  170.004)
    assert reckoner.linear == pytest.approx(0.01, rel=0.01)
    assert reckoner.x == pytest.approx(0.7, rel=0.01)


def test_repeated_counts_are_corrected() -> None:
    for control_hz, over in ((96e6 / 65536, 50 / (2 * 96e6 / 65536)), (100.0, 0.25)):
        board, reckoner = fresh(control_hz=control_hz)
        raw, start = 0, board.read_ticks[0]
        for answer, stamp in board.run(0.3, 0.3, 20.0):
            raw += answer.ticks_left
            reckoner.feed(answer, stamp)
        true = board.read_ticks[0] - start
        assert raw / true - 1 == pytest.approx(over, rel=0.05), "the board over-counts"
        assert abs(reckoner.x / (true * TICK) - 1) < 0.05 * over


@pytest.mark.parametrize("v", [0.3, 0.0], ids=["arc", "spin"])
def test_lost_answers_are_bridged_and_counted(v: float) -> None:
    board, reckoner = fresh()
    naive = DeadReckoner(GEOMETRY)  # told nothing of the losses: the lost ticks are gone
    naive.feed(Response(), 0.0)
    covariance = []
    rng = random.Random(3)
    lost = dropped = 0
    for answer, stamp in board.run(v - 0.3 * B / 2, v + 0.3 * B / 2, 20.0):
        if rng.random() < 0.05:
            lost, dropped = lost + 1, dropped + 1
            continue
        before = reckoner.covariance[8]
        reckoner.feed(answer, stamp, lost=lost)
        naive.feed(answer, stamp)
        covariance.append((lost, reckoner.covariance[8] - before))
        lost = 0
    assert dropped > 20 and reckoner.gaps == sum(1 for n, _ in covariance if n)
    position, heading = errors(board, reckoner)
    assert heading < 0.01 and position < 0.03
    normal = max(g for n, g in covariance if not n)
    assert min(g for n, g in covariance if n) > normal, "each gap inflates the heading variance"
    assert errors(board, naive)[1] > 10 * heading


def test_covariance_symmetric_psd_and_never_gains_information() -> None:
    board, reckoner = fresh()
    moves = [(0.3, 0.0, 3.0), (0.3, 0.5, 4.0), (0.0, -1.0, 2.0), (-0.2, 0.2, 3.0)]
    rng = random.Random(5)
    previous = np.array(reckoner.covariance).reshape(3, 3)
    px, py = reckoner.x, reckoner.y
    for v, w, seconds in moves:
        lost = 0
        for answer, stamp in board.run(v - w * B / 2, v + w * B / 2, seconds):
            if rng.random() < 0.03:
                lost += 1
                continue
            reckoner.feed(answer, stamp, lost=lost)
            lost = 0
            sigma = np.array(reckoner.covariance).reshape(3, 3)
            assert np.array_equal(sigma, sigma.T)
            assert np.linalg.eigvalsh(sigma).min() >= -1e-15
            shear = np.array([[1, 0, -(reckoner.y - py)], [0, 1, reckoner.x - px], [0, 0, 1]])
            gained = sigma - shear @ previous @ shear.T
            assert np.linalg.eigvalsh(gained).min() >= -1e-15, "no step may gain information"
            assert sigma[2, 2] >= previous[2, 2]
            assert np.linalg.det(sigma) >= np.linalg.det(previous) - 1e-30
            previous, px, py = sigma, reckoner.x, reckoner.y
    grid = reckoner.pose_covariance()
    assert len(grid) == 36 and grid[35] == previous[2, 2] and grid[14] == 0.0
    assert previous[0, 0] > 0 and previous[1, 1] > 0


def test_covariance_grows_with_distance() -> None:
    traces = []
    for seconds in (2.0, 4.0, 8.0):
        board, reckoner = fresh()
        drive(board, reckoner, 0.3, 0.0, seconds)
        traces.append(reckoner.covariance[0] + reckoner.covariance[4])
    assert traces[0] < traces[1] < traces[2]


def test_reset_sets_pose_and_clears_covariance() -> None:
    board, reckoner = fresh()
    drive(board, reckoner, 0.3, 0.3, 3.0, drop=0.1)
    assert reckoner.gaps > 0 and reckoner.covariance[0] > 0
    reckoner.reset(1.0, -2.0, 3.5)
    assert (reckoner.x, reckoner.y, reckoner.theta_unwrapped) == (1.0, -2.0, 3.5)
    assert reckoner.theta == pytest.approx(3.5 - 2 * math.pi)
    assert reckoner.covariance == (0.0,) * 9 and reckoner.gaps == 0
    with pytest.raises(ValueError):
        reckoner.reset(math.nan)


def test_new_geometry_applies_from_the_next_answer() -> None:
    reckoner = DeadReckoner(GEOMETRY, control_hz=1e9)
    reckoner.feed(Response(delta_millis=20), 0.0)
    wide = Geometry(0.5, 0.6, 0.6, 1000, 1000)
    ticks = Response(ticks_left=100, ticks_right=100, delta_millis=20)
    reckoner.set_geometry(wide)
    assert reckoner.geometry == GEOMETRY
    reckoner.feed(ticks, 0.02)
    assert reckoner.x == pytest.approx(0.06) and reckoner.geometry == wide


def test_twist_covariance_layout() -> None:
    board, reckoner = fresh()
    drive(board, reckoner, 0.3, 0.3, 1.0)
    twist = reckoner.twist_covariance()
    assert len(twist) == 36 and twist[0] > 0 and twist[35] > 0 and twist[5] == twist[30]
    assert sum(abs(v) for i, v in enumerate(twist) if i not in (0, 5, 30, 35)) == 0


def test_bad_parameters_are_refused() -> None:
    with pytest.raises(ValueError):
        Geometry(0.0, 0.6, 0.6, 100, 100)
    with pytest.raises(ValueError):
        ErrorModel(k_left=-1.0)
    with pytest.raises(ValueError):
        DeadReckoner(GEOMETRY, control_hz=0.0)


def test_the_reckoner_is_pure_and_shares_nothing_with_the_emulator() -> None:
    """Importing it loads the standard library and protocol/ only: no emulator, no I/O."""
    probe = ("import json, sys; before = set(sys.modules); import p3dx_web.odometry.reckoner; "
             "print(json.dumps(sorted({n.partition('.')[0] for n in set(sys.modules) - before})))")
    result = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                            timeout=60, check=True, cwd=Path(__file__).parents[2])
    loaded = set(json.loads(result.stdout))
    assert loaded - {"p3dx_web", "protocol"} <= set(sys.stdlib_module_names), loaded
    assert not loaded & {"emulator", "asyncio", "socket", "serial", "threading", "numpy"}


def test_odd_answers_never_raise() -> None:
    """Zero milliseconds, NaN board pose, huge ticks: the reckoner keeps going, finite."""
    for repeated in (True, False):
        reckoner = DeadReckoner(GEOMETRY, repeated_counts=repeated)
        reckoner.feed(Response(delta_millis=0), 0.0)
        reckoner.feed(Response(ticks_left=5, ticks_right=5, delta_millis=0), 0.0)
        reckoner.feed(Response(ticks_left=5, ticks_right=7, position_x=math.nan,
                               orientation_x=math.nan, delta_millis=0), 0.001, lost=2)
        reckoner.feed(Response(ticks_left=2**31 - 1, ticks_right=-(2**31), delta_millis=1), 0.1)
        assert all(math.isfinite(v) for v in (reckoner.x, reckoner.y, reckoner.theta))
        assert all(math.isfinite(v) for v in reckoner.pose_covariance())
