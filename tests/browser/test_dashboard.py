"""The dashboard in a real Chromium against the real demo server and emulator."""

from __future__ import annotations

import math
import os
import re
import struct
from pathlib import Path
from urllib.parse import urlsplit

import pytest
from playwright.sync_api import Browser, Page, Route, expect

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


def test_config_forms_work_in_config_and_pressing_run_shows_no_error(
    dashboard: Page, server: Server
) -> None:
    """First in the module: the demo starts in Config, where configuration works; pressing
    Run brings no error toast (the page's own zero), and disables the forms with the reason."""
    assert server.state()["mode"] == "config"
    note = dashboard.get_by_test_id("config-note")
    expect(note).to_be_hidden()
    before = server.get("/api/config/pid")
    dashboard.get_by_test_id("config-pid").locator("summary").click()
    proportional = dashboard.get_by_test_id("pid-left-proportional")
    wait_until(lambda: proportional.input_value() != "", what="the PID form prefilled")
    result = dashboard.get_by_test_id("pid-result")
    # A value the server would refuse is caught in the page and nothing is sent.
    kept = proportional.input_value()
    proportional.fill("fast")
    dashboard.get_by_test_id("pid-submit").click()
    wait_until(lambda: "Not sent" in result.inner_text(), what="client-side validation")
    proportional.fill(kept)
    dashboard.get_by_test_id("pid-submit").click()
    wait_until(lambda: result.inner_text() == "Ok", what="Ok from the firmware")
    assert server.get("/api/config/pid") == before

    dashboard.get_by_role("heading", name="Drive").click()  # the page has the keyboard focus
    dashboard.get_by_test_id("mode-run").click()
    wait_until(lambda: server.state()["mode"] == "run", what="Run mode")
    wait_until(lambda: dashboard.get_by_test_id("mode-value").inner_text() == "run", what="shown")
    dashboard.wait_for_timeout(800)  # the refusal of a zero would come back within this
    assert dashboard.get_by_test_id("message").is_hidden(), dashboard.get_by_test_id(
        "message").inner_text()
    expect(dashboard.get_by_test_id("pid-submit")).to_be_disabled()
    expect(note).to_contain_text("before the first Run")
    expect(dashboard.get_by_test_id("event-list")).to_contain_text("Mode config → run")
    expect(dashboard.get_by_test_id("driver-status").locator(".driver-text")).to_have_text(
        "You are driving")
    # Demo mode: the page says what the red ghost in the scene is.
    expect(dashboard.get_by_test_id("scene-legend")).to_contain_text("demo only")
    dashboard.get_by_test_id("config-pid").locator("summary").click()
    dashboard.evaluate("document.querySelector('.panel').scrollTop = 0")


def test_a_drag_in_the_scene_keeps_space_as_the_estop(driving: Page, server: Server) -> None:
    frame_element = driving.get_by_test_id("viser-frame")
    frame = frame_element.element_handle().content_frame()
    assert frame is not None
    frame.wait_for_selector("canvas", timeout=30_000)
    box = frame_element.bounding_box()
    assert box is not None
    x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    driving.mouse.move(x, y)
    driving.mouse.down()
    driving.mouse.move(x + 120, y + 40, steps=8)  # orbit the camera
    driving.mouse.up()
    # The page takes the keys back by itself (a person's next key press is ~100 ms away; a
    # loaded machine may need longer, so wait for it rather than race it).
    wait_until(lambda: driving.evaluate("document.activeElement?.tagName") != "IFRAME",
               what="the keyboard focus back on the page")
    driving.keyboard.press("Space")
    wait_until(lambda: server.state()["emergency"]["active"], what="e-stop after Space")
    banner = driving.get_by_test_id("emergency-banner")
    wait_until(lambda: "by this page" in banner.inner_text(), what="the banner naming the page")
    driving.get_by_test_id("estop-release").click()
    wait_until(lambda: not server.state()["emergency"]["active"], what="release")


def test_during_an_estop_values_are_stale_and_the_command_is_zero(
    driving: Page, server: Server
) -> None:
    start = server.pose()
    driving.keyboard.down("KeyW")
    wait_until(lambda: forward_progress(server, start) > 0.05, what="driving forward")
    server.post("/api/emergency", {"active": True})  # a script latches it, not this page
    driving.keyboard.up("KeyW")
    # The board answers no status in Emergency: the page greys the values and shows the age.
    age = driving.get_by_test_id("odometry-age")
    wait_until(lambda: "stale" in (age.text_content() or ""), what="the odometry marked stale")
    expect(driving.get_by_test_id("odometry-card")).to_have_class(re.compile(r"\bstale\b"))
    expect(driving.get_by_test_id("command-readout")).to_have_text("0.00 m/s · 0.00 rad/s (e-stop)")
    banner = driving.get_by_test_id("emergency-banner")
    wait_until(lambda: "by a REST client" in banner.inner_text(), what="the source named")
    wait_until(lambda: server.state()["odometry_age"] > 1.0, what="the state's odometry age")
    expect(driving.get_by_test_id("event-list")).to_contain_text(
        "E-stop latched by a REST client")
    server.post("/api/emergency", {"active": False})
    wait_until(lambda: age.text_content() == "", what="fresh values after the release")


def test_the_page_names_estop_sources_and_why_it_cannot_drive(dashboard: Page) -> None:
    """The page's words (wording.js, eventlog.js) for what the browser run cannot provoke:
    another dashboard, the board's watchdog, a fault pin, a lost link."""
    said = dashboard.evaluate("""async () => {
        const w = await import("./wording.js");
        const log = await import("./eventlog.js");
        const mine = new Set(["abc"]);
        const base = { teleopOpen: true, robotConnected: true, emergency: false, mode: "run" };
        return {
            page: w.emergencySourceText("page:abc", mine),
            other: w.emergencySourceText("page:xyz", mine),
            rest: w.emergencySourceText("api", mine),
            board: w.emergencySourceText("firmware", mine),
            none: w.emergencySourceText(null, mine),
            config: w.driveBlocker({ ...base, mode: "config",
                                     blocker: { code: "not_run", message: "m" } }),
            latched: w.driveBlocker({ ...base, blocker: { code: "estop_latched", message: "m" } }),
            nolink: w.driveBlocker({ ...base, blocker: { code: "link_down", message: "m" } }),
            reset: w.driveBlocker({ ...base, blocker: { code: "needs_reset", message: "Reset" } }),
            can: w.driveBlocker(base),
            fault: log.boardEventText({ kind: "fault_pin", result: "Error_FaultPinTriggered" }),
            changes: [
                { kind: "link", connected: false, reason: null },
                { kind: "stall", stalled: true },
                { kind: "mode", previous: "run", mode: "unknown" },
                { kind: "estop", latched: true, source: "firmware" },
                { kind: "board", event: { kind: "uart_error", result: "Error_Uart" } },
            ].map((entry) => log.historyEntry(
                entry, (source) => (source === "firmware" ? " by the board" : ""))),
            seat: log.stateChanges({ driver: "a", you: "a" }, { driver: "b", you: "a" }),
        };
    }""")
    assert said == {
        "page": "this page", "other": "another dashboard", "rest": "a REST client",
        "board": "the board (its watchdog or user button)", "none": "",
        "config": "Config mode (press Run)", "latched": "e-stop latched",
        "nolink": "no link to the robot", "reset": "Reset", "can": "",
        "fault": "Board: motor driver fault pin (Error_FaultPinTriggered)",
        "changes": [["link", "Robot link down"], ["link", "The board went silent (stalled)"],
                    ["mode", "Mode run → unknown"], ["estop", "E-stop latched by the board"],
                    ["board", "Board: UART error on the board (Error_Uart)"]],
        "seat": [["driver", "Another client drives now"]],
    }


def test_holding_w_drives_forward_and_release_stops(driving: Page, server: Server) -> None:
    start = server.pose()
    driving.keyboard.down("KeyW")
    wait_until(lambda: server.commanded_linear() > 0, what="a forward command on the wire")
    wait_until(lambda: forward_progress(server, start) > 0.05, what="odometry moving forward")
    assert abs(turned(server, start)) < 0.2
    driving.keyboard.up("KeyW")
    wait_until(server.is_stopped, what="zero command after releasing W")


def test_joystick_drag_turns_the_robot(driving: Page, server: Server) -> None:
    driving.get_by_test_id("joystick").scroll_into_view_if_needed()  # the panel scrolls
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


def test_power_cycle_button_resets_the_demo_board_into_config(
    driving: Page, server: Server
) -> None:
    """The demo's stand-in for the robot's reset button: Run → Config needs one on this firmware."""
    button = driving.get_by_test_id("power-cycle")
    assert button.is_visible()
    button.click()
    wait_until(lambda: server.state()["mode"] == "config", what="Config after the power cycle")
    wait_until(lambda: "power-cycled" in driving.get_by_test_id("message").inner_text(),
               what="the page saying so")
    state = server.state()
    assert state["configured"] is True and state["emergency"]["latched"] is False
    assert server.is_stopped()


def test_keys_typed_into_a_form_field_do_not_drive(driving: Page, server: Server) -> None:
    driving.get_by_test_id("config-robot").locator("summary").click()
    field = driving.get_by_test_id("robot-baseline")
    field.click()
    sends_before = driving.evaluate("window.__teleopSocket().velocitySends")
    driving.keyboard.down("KeyW")
    driving.wait_for_timeout(300)
    driving.keyboard.up("KeyW")
    expect(field).to_have_value(re.compile("w"))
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


@pytest.mark.parametrize(("path", "rendered"),
                         [("/docs", ".opblock"), ("/redoc", "[data-section-id]")])
def test_api_docs_render_offline(browser: Browser, server: Server, path: str,
                                 rendered: str) -> None:
    """Swagger UI and ReDoc render with every request kept on this server (none outside)."""
    context = browser.new_context()
    outside: list[str] = []
    try:
        page = context.new_page()
        # a request the page's policy blocks never reaches route(): count those as well
        page.on("console", lambda message: "Content Security Policy" in message.text
                and outside.append(message.text))

        def keep_local(route: Route) -> None:
            if urlsplit(route.request.url).netloc == urlsplit(server.base_url).netloc:
                route.continue_()
            else:
                outside.append(route.request.url)
                route.abort()

        page.route("**/*", keep_local)
        page.goto(server.base_url + path)
        page.locator(rendered).first.wait_for(timeout=30_000)
        expect(page.locator("body")).to_contain_text("/ws/teleop")  # the WebSocket docs too
        page.wait_for_load_state("networkidle")  # ReDoc's sidebar logo loads after it renders
    finally:
        context.close()
    assert outside == []
