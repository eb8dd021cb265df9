"""The motion panel in real Chromium: a motion started over REST shows, and Cancel stops it."""

from __future__ import annotations

import pytest
from playwright.sync_api import Page, expect

from tests.browser.browser_support import Server, wait_until

pytestmark = pytest.mark.browser


def test_a_running_motion_shows_and_cancel_stops_it(driving: Page, server: Server) -> None:
    panel = driving.get_by_test_id("motion-panel")
    expect(panel).to_be_hidden()  # nothing started yet
    answer = server.post("/api/motion", {"kind": "drive", "distance": 5.0})
    assert answer.status_code == 202, answer.text
    panel.wait_for(state="visible", timeout=10_000)
    expect(driving.get_by_test_id("motion-kind")).to_have_text("drive")
    expect(driving.get_by_test_id("motion-state")).to_have_text("running")
    wait_until(lambda: float(driving.get_by_test_id("motion-progress").evaluate("e => e.value"))
               > 0.02, what="progress shown")
    driving.get_by_test_id("motion-cancel").click()
    wait_until(lambda: server.get("/api/motion")["state"] == "cancelled", what="cancelled")
    assert server.get("/api/motion")["reason"] == "cancelled from a dashboard"
    expect(driving.get_by_test_id("motion-state")).to_have_text("cancelled")
    expect(driving.get_by_test_id("motion-reason")).to_have_text("cancelled from a dashboard")
    expect(driving.get_by_test_id("motion-cancel")).to_be_hidden()
    wait_until(server.is_stopped, what="zero on the wire after Cancel")
