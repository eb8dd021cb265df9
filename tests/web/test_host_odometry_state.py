"""`HostOdometry.state()` / `restore()`: the estimate a recording keeps at each origin
continues bit for bit, through JSON, with answers lost and a link-up pending."""

from __future__ import annotations

import json
import random

import pytest

from p3dx_web.odometry.host import HostOdometry
from p3dx_web.odometry.reckoner import ErrorModel
from protocol import DEFAULT_ROBOT, ConfigRobot
from tests.web.tick_board import TickBoard

OTHER = ConfigRobot(0.35, 0.5, 0.51, 19150, 19200)


def test_a_restored_estimate_continues_exactly() -> None:
    board = TickBoard()
    live = HostOdometry(DEFAULT_ROBOT, control_hz=board.control_hz,
                        errors=ErrorModel(k_left=2e-4, gap_rate_sigma=0.2))
    rng = random.Random(3)
    answers = board.run(0.2, 0.35, 4.0)
    half = len(answers) // 2
    for seq, (answer, stamp) in enumerate(answers[:half]):
        if rng.random() < 0.05:
            live.on_lost(stamp)
            continue
        live.on_status(answer, stamp, seq)
    live.on_config(OTHER)  # pending: applies from the next answer
    live.on_lost()  # the link lost sight of the board
    live.reset(0.5, -1.0, 3.0)
    state = json.loads(json.dumps(live.state()))  # as a recording holds it
    again = HostOdometry(DEFAULT_ROBOT)  # another geometry, rate and error model
    again.restore(state)
    assert again.state() == live.state()
    for seq, (answer, stamp) in enumerate(answers[half:], start=half):
        if seq % 17 == 0:
            live.on_lost(stamp)
            again.on_lost(stamp)
            continue
        assert again.on_status(answer, stamp, seq) == live.on_status(answer, stamp, seq)
    assert live.reckoner.gaps > 0 and live.reckoner.geometry.baseline == OTHER.baseline


def test_a_link_up_pending_is_kept() -> None:
    board = TickBoard()
    live = HostOdometry(DEFAULT_ROBOT, control_hz=board.control_hz)
    answers = board.run(0.3, 0.0, 1.0)
    for seq, (answer, stamp) in enumerate(answers[:20]):
        live.on_status(answer, stamp, seq)
    live.on_link_up()
    again = HostOdometry(DEFAULT_ROBOT, control_hz=board.control_hz)
    again.restore(json.loads(json.dumps(live.state())))
    answer, stamp = answers[20]
    assert again.on_status(answer, stamp, 20) == live.on_status(answer, stamp, 20)
    assert live.reckoner.gaps == 1


BROKEN = {"empty": lambda whole: {},
          "no reckoner": lambda whole: {k: v for k, v in whole.items() if k != "reckoner"},
          "a reckoner field missing": lambda whole: {
              **whole, "reckoner": {k: v for k, v in whole["reckoner"].items() if k != "cov"}},
          "a pose that is not a number": lambda whole: {
              **whole, "reckoner": {**whole["reckoner"], "x": "far"}},
          "a geometry that cannot be": lambda whole: {
              **whole, "reckoner": {**whole["reckoner"], "geometry": {
                  **whole["reckoner"]["geometry"], "baseline": -1.0}}}}


@pytest.mark.parametrize("name", list(BROKEN))
def test_a_state_that_is_not_one_is_refused_and_changes_nothing(name: str) -> None:
    board = TickBoard()
    odometry = HostOdometry(DEFAULT_ROBOT, control_hz=board.control_hz)
    for seq, (answer, stamp) in enumerate(board.run(0.3, 0.2, 0.5)):
        odometry.on_status(answer, stamp, seq)
    before = odometry.state()
    with pytest.raises((KeyError, ValueError, TypeError)):
        odometry.restore(BROKEN[name](json.loads(json.dumps(before))))
    assert odometry.state() == before
