"""The corrected [robot] table written into a profile: values replaced, the rest kept."""

from __future__ import annotations

from pathlib import Path

from p3dx_web.calibration.profile_store import render, with_robot
from p3dx_web.control.profile import DEMO_PROFILE_PATH, load_requests
from protocol import ConfigRobot

ROBOT = ConfigRobot(0.3465123, 0.61, 0.616, 38300, 76600)


def robot_in(path: Path) -> ConfigRobot:
    return next(r for r in load_requests(path) if isinstance(r, ConfigRobot))


def test_with_robot_replaces_the_values_and_keeps_comments_and_tables(tmp_path: Path) -> None:
    original = DEMO_PROFILE_PATH.read_text()
    text = with_robot(original, ROBOT)
    path = tmp_path / "p.toml"
    path.write_text(text)
    assert robot_in(path) == ROBOT
    assert load_requests(path)[1:] == load_requests(DEMO_PROFILE_PATH)[1:]  # pid, led kept
    assert "# 19150 lines, counted ×2" in text and "# Gains:" in text
    assert len(text.splitlines()) == len(original.splitlines())


def test_a_profile_rendered_from_requests_loads_back(tmp_path: Path) -> None:
    requests = [ROBOT, *load_requests(DEMO_PROFILE_PATH)[1:]]
    path = tmp_path / "r.toml"
    path.write_text(render(requests))
    assert load_requests(path) == requests
