"""The dashboard in a real Chromium against the real demo server and emulator."""

from __future__ import annotations

import math
import os
import struct
from pathlib import Path
from urllib.parse import urlsplit

import pytest
from playwright.sync_api import Page

from tests.browser.browser_support import REPO, Server, wait_until

pytestmark = pytest.mark.browser


def forward_progress(server: Server, start: tuple[float, float, float]) -> float:
    """Metres travelled along the starting heading since `start`."""
    x, y, _ = server.pose()
    return (x - start[0]) * math.cos(start[2]) + (y - start[1]) * math.sin(start[2])


def turned(server: Server, start: tuple[float, float, float]) -> float:
    """Radians turned counter-clockwise since `start`, wrapped to (-π, π]."""
    delta = server.pose()[2] - start[2]
    return math.atan2(math.sin(delta), math.cos(delta))


def tidy_for_screenshot(page: Page) -> None:
    """Scroll the panel to the top, drop focus rings, close viser's software-WebGL notice."""
    page.evaluate("document.activeElement?.blur(); document.querySelector('.panel').scrollTop = 0")
    frame = page.get_by_test_id("viser-frame").element_handle().content_frame()
    if frame is not None:
        close = frame.locator(".mantine-Notification-closeButton")
        if close.count() > 0:
            close.first.click()
    # Clicking into the scene moved the focus there (and stopped teleop): take it back.
    page.get_by_role("heading", name="Drive").click()


def test_holding_w_drives_forward_and_release_stops(driving: Page, server: Server) -> None:
    start = server.pose()
    driving.keyboard.down("KeyW")
    wait_until(lambda: server.commanded_linear() > 0, what="a forward command on the wire")
    wait_until(lambda: forward_progress(server, start) > 0.05, what="odometry moving forward")
    assert abs(turned(server, start)) < 0.2
    driving.keyboard.up("KeyW")
    wait_until(server.is_stopped, what="zero command after releasing W")


def test_joystick_drag_turns_the_robot(driving: Page, server: Server) -> None:
    box = driving.get_by_test_id("joystick").bounding_box()
    assert box is not None
    centre_x, centre_y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    start = server.pose()
    driving.mouse.move(centre_x, centre_y)
    driving.mouse.down()
    driving.mouse.move(centre_x - box["width"] * 0.4, centre_y, steps=5)
    wait_until(lambda: server.state()["command"]["angular"] > 0, what="a left-turn command")
    wait_until(lambda: turned(server, start) > 0.15, what="θ growing in a left turn")
    driving.mouse.up()
    wait_until(server.is_stopped, what="zero command after letting go of the joystick")


def test_gamepad_drives_only_while_deadman_is_held(driving: Page, server: Server) -> None:
    driving.evaluate("window.__fakePad = window.__makePad([0, -0.8, 0, 0], false)")
    status = driving.get_by_test_id("gamepad-status")
    wait_until(lambda: status.inner_text() == "hold LB", what="the page to see the gamepad")
    start = server.pose()
    # Stick pushed but no deadman: a few send periods pass and nothing is commanded.
    driving.wait_for_timeout(500)
    assert server.is_stopped()
    assert abs(forward_progress(server, start)) < 0.01
    driving.evaluate("window.__fakePad = window.__makePad([0, -0.8, 0, 0], true)")
    wait_until(lambda: server.commanded_linear() > 0, what="a forward command with LB held")
    wait_until(lambda: forward_progress(server, start) > 0.05, what="odometry moving forward")
    driving.evaluate("window.__fakePad = window.__makePad([0, -0.8, 0, 0], false)")
    wait_until(server.is_stopped, what="zero command after letting go of LB")


def test_space_and_button_latch_the_emergency_and_release_works(
    driving: Page, server: Server
) -> None:
    driving.keyboard.press("Space")
    wait_until(lambda: server.state()["emergency"]["active"], what="emergency after Space")
    wait_until(lambda: server.state()["mode"] == "emergency", what="firmware in Emergency")
    banner = driving.get_by_test_id("emergency-banner")
    banner.wait_for(state="visible")
    # Latched: driving is refused until released.
    driving.keyboard.down("KeyW")
    driving.wait_for_timeout(300)
    driving.keyboard.up("KeyW")
    assert server.state()["emergency"]["active"]
    assert server.is_stopped()
    # Space on a focused Release button is still the e-stop, never a release.
    driving.get_by_test_id("estop-release").focus()
    driving.keyboard.press("Space")
    driving.wait_for_timeout(300)
    assert server.state()["emergency"]["active"]

    driving.get_by_test_id("estop-release").click()
    wait_until(lambda: not server.state()["emergency"]["active"], what="release")
    banner.wait_for(state="hidden")

    driving.get_by_test_id("estop").click()
    wait_until(lambda: server.state()["emergency"]["active"], what="emergency after the button")
    driving.get_by_test_id("estop-release").click()
    wait_until(lambda: not server.state()["emergency"]["active"], what="second release")
    wait_until(lambda: server.state()["mode"] == "run", what="back in Run after release")
    assert server.is_stopped()


def test_pid_form_shows_the_firmware_result(driving: Page, server: Server) -> None:
    before = server.get("/api/config/pid")
    driving.get_by_test_id("config-pid").locator("summary").click()
    proportional = driving.get_by_test_id("pid-left-proportional")
    wait_until(lambda: proportional.input_value() != "", what="the PID form prefilled")
    result = driving.get_by_test_id("pid-result")

    # In Run mode the firmware refuses configuration; the page names the error and the fix.
    driving.get_by_test_id("pid-submit").click()
    wait_until(lambda: "Error_Command_NotAvailable" in result.inner_text(), what="refusal")
    assert "switch to Config first" in result.inner_text()

    # A value the server would refuse is caught in the page and nothing is sent.
    kept = proportional.input_value()
    proportional.fill("fast")
    driving.get_by_test_id("pid-submit").click()
    wait_until(lambda: "Not sent" in result.inner_text(), what="client-side validation")
    proportional.fill(kept)

    # This firmware cannot leave Run without a reset: the page says so by the forms, and in
    # the demo its Power-cycle button resets the board into Config (profile pushed again).
    assert "only before Run" in driving.get_by_test_id("config-note").inner_text()
    driving.get_by_test_id("power-cycle").click()
    wait_until(lambda: server.state()["mode"] == "config", what="config mode")
    driving.get_by_test_id("pid-submit").click()
    wait_until(lambda: result.inner_text() == "Ok", what="Ok from the firmware")
    assert server.get("/api/config/pid") == before
    driving.get_by_test_id("config-pid").locator("summary").click()


def test_hiding_the_tab_stops_the_robot(driving: Page, server: Server) -> None:
    driving.keyboard.down("KeyW")
    wait_until(lambda: server.commanded_linear() > 0, what="a forward command")
    driving.evaluate("window.__setHidden(true)")
    # W is still held down, but the page stopped: the command on the wire goes to zero.
    wait_until(server.is_stopped, what="zero command after the tab was hidden")
    assert driving.evaluate("document.hidden") is True
    driving.keyboard.up("KeyW")


def test_losing_the_websocket_stops_and_reconnecting_never_moves(
    driving: Page, server: Server
) -> None:
    driving.keyboard.down("KeyW")
    wait_until(lambda: server.commanded_linear() > 0, what="a forward command")
    sockets_before = driving.evaluate("window.__sockets.length")
    driving.evaluate("window.__teleopSocket().close()")
    wait_until(server.is_stopped, what="zero command after the teleop socket closed")
    # The page reconnects by itself; W is still held but nothing is sent until it is pressed again.
    wait_until(
        lambda: (
            driving.evaluate("window.__sockets.length") > sockets_before
            and driving.evaluate("window.__teleopSocket().readyState") == 1
        ),
        what="the teleop socket reconnected",
    )
    driving.get_by_test_id("driver-status").get_by_text("You are driving").wait_for()
    driving.wait_for_timeout(300)
    assert driving.evaluate("window.__teleopSocket().velocitySends") == 0
    assert server.is_stopped()
    driving.keyboard.up("KeyW")


def test_keys_typed_into_a_form_field_do_not_drive(driving: Page, server: Server) -> None:
    driving.get_by_test_id("config-robot").locator("summary").click()
    field = driving.get_by_test_id("robot-baseline")
    field.click()
    sends_before = driving.evaluate("window.__teleopSocket().velocitySends")
    driving.keyboard.down("KeyW")
    driving.wait_for_timeout(300)
    driving.keyboard.up("KeyW")
    assert "w" in field.input_value()
    assert driving.evaluate("window.__teleopSocket().velocitySends") == sends_before
    assert server.is_stopped()
    field.press("Backspace")
    driving.get_by_test_id("config-robot").locator("summary").click()


def test_viser_scene_loads_and_connects(driving: Page, server: Server) -> None:
    viser = urlsplit(server.get("/api/info")["viser_url"])
    frame_element = driving.get_by_test_id("viser-frame")
    embedded = urlsplit(frame_element.get_attribute("src") or "")
    # Same server, under the other loopback name (a separate site, so a separate process).
    assert (embedded.hostname, embedded.port) == ("localhost", viser.port)
    frame = frame_element.element_handle().content_frame()
    assert frame is not None
    frame.wait_for_selector("canvas", timeout=30_000)
    # Viser's own connection indicator shows its websocket state.
    frame.get_by_text("Connected", exact=True).wait_for(timeout=30_000)
    assert frame.get_by_text("Inactive", exact=True).count() == 0


def test_screenshot_while_driving(driving: Page, server: Server, tmp_path: Path) -> None:
    """A screenshot while driving; P3DX_UPDATE_SCREENSHOT=1 writes it to docs/dashboard.png."""
    tidy_for_screenshot(driving)
    start = server.pose()
    for key in ("Shift", "KeyW"):
        driving.keyboard.down(key)
    wait_until(lambda: forward_progress(server, start) > 0.4, what="a straight stretch")
    driving.keyboard.down("KeyA")
    wait_until(lambda: turned(server, start) > 1.5, what="an arc on the trail")
    update = os.environ.get("P3DX_UPDATE_SCREENSHOT") == "1"
    path = REPO / "docs" / "dashboard.png" if update else tmp_path / "dashboard.png"
    driving.screenshot(path=str(path))
    for key in ("KeyA", "KeyW", "Shift"):
        driving.keyboard.up(key)
    wait_until(server.is_stopped, what="zero command after the screenshot")
    header = path.read_bytes()[:24]
    assert header[:8] == b"\x89PNG\r\n\x1a\n"
    assert struct.unpack(">II", header[16:24]) == (1280, 800)
