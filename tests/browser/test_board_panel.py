"""The demo's Board panel in real Chromium: the battery and the user button from the page."""

from __future__ import annotations

from playwright.sync_api import Page

from tests.browser.browser_support import Server, wait_until


def board(server: Server) -> dict[str, object]:
    """The emulated board's state, as the endpoint dumps it."""
    response = server.post("/api/demo/board", {"action": "dump"})
    assert response.status_code == 200, response.text
    state = response.json()["board"]
    assert isinstance(state, dict)
    return state


def test_board_panel_sets_the_battery_and_presses_the_user_button(
    driving: Page, server: Server
) -> None:
    panel = driving.get_by_test_id("board-panel")
    assert panel.is_visible()
    panel.locator("summary").click()
    driving.get_by_test_id("board-battery").fill("11.8")
    driving.get_by_test_id("board-battery-set").click()
    wait_until(lambda: "Battery set: 11.80 V" in driving.get_by_test_id("message").inner_text(),
               what="the page saying so")
    assert board(server)["battery_volts"] == 11.8
    driving.get_by_test_id("board-user-short").click()
    wait_until(lambda: server.state()["emergency"]["latched"], what="the server's e-stop")
    assert server.state()["emergency"]["source"] == "firmware"
    wait_until(lambda: board(server)["mode"] == "emergency", what="the board in Emergency")
    assert "User button pressed" in driving.get_by_test_id("message").inner_text()
