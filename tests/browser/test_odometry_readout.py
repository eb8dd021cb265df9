"""The page's odometry card: the board's own pose, the gap count and (demo) each drift."""

from __future__ import annotations

import re

import pytest
from playwright.sync_api import Page, expect

from tests.browser.browser_support import Server, wait_until

pytestmark = pytest.mark.browser
DRIFT = re.compile(r"^\d+\.\d{3} m, -?\d+\.\d°$")


def test_in_config_the_page_shows_the_held_pose_marked_stale(dashboard: Page,
                                                              server: Server) -> None:
    """The board answers no status in Config: the server's held pose (5 Hz, no twist) is
    shown, greyed as stale, with no velocity (first in the module: the demo starts in Config)."""
    assert server.state()["mode"] == "config"
    expect(dashboard.get_by_test_id("readout-x")).to_have_text(re.compile(r"^-?\d+\.\d{3}$"))
    expect(dashboard.get_by_test_id("readout-v")).to_have_text("–")
    expect(dashboard.get_by_test_id("odometry-age")).to_have_text(re.compile(r"held|stale"))
    expect(dashboard.get_by_test_id("odometry-card")).to_have_class(re.compile(r"\bstale\b"))


def test_readout_shows_the_board_pose_gaps_and_drift(driving: Page, server: Server) -> None:
    driving.keyboard.down("KeyA")  # turn in place: the board's heading misses it
    wait_until(lambda: abs(server.pose()[2]) > 0.3, what="the server's heading turning")
    driving.keyboard.up("KeyA")
    wait_until(server.is_stopped, what="zero after releasing A")
    board = driving.get_by_test_id("readout-firmware")
    wait_until(lambda: board.inner_text().endswith("°"), what="the board's pose on the page")
    expect(driving.get_by_test_id("readout-gaps")).to_have_text(re.compile(r"^\d+$"))
    drift = driving.get_by_test_id("odometry-drift")
    wait_until(drift.is_visible, what="the demo's drift line")
    expect(driving.get_by_test_id("drift-host")).to_have_text(DRIFT)
    expect(driving.get_by_test_id("drift-firmware")).to_have_text(DRIFT)
    state = server.state()
    assert abs(state["drift"]["host"]["heading"]) < abs(state["drift"]["firmware"]["heading"])
