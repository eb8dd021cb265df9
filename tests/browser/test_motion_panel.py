"""The motion panel in real Chromium: a motion started over REST shows, and Cancel stops it."""

from __future__ import annotations

import pytest
from playwright.sync_api import Page

from tests.browser.browser_support import Server, wait_until

pytestmark = pytest.mark.browser


def test_a_running_motion_shows_and_cancel_stops_it(driving: Page, server: Server) -> None:
    panel = driving.get_by_test_id("motion-panel")
    assert panel.is_hidden()  # nothing started yet
    answer = server.post("/api/motion", {"kind": "drive", "distance": 5.0})
    assert answer.status_code == 202, answer.text
    panel.wait_for(state="visible", timeout=10_000)
    assert driving.get_by_test_id("motion-kind").text_content() == "drive"
    assert driving.get_by_test_id("motion-state").text_content() == "running"
    wait_until(lambda: float(driving.get_by_test_id("motion-progress").evaluate("e => e.value"))
               > 0.02, what="progress shown")
    driving.get_by_test_id("motion-cancel").click()
    wait_until(lambda: server.get("/api/motion")["state"] == "cancelled", what="cancelled")
    assert server.get("/api/motion")["reason"] == "cancelled by the API"
    wait_until(lambda: driving.get_by_test_id("motion-state").text_content() == "cancelled",
               what="the panel shows it ended")
    assert driving.get_by_test_id("motion-cancel").is_hidden()
    wait_until(server.is_stopped, what="zero on the wire after Cancel")
