"""The record button and the replay controls in real Chromium, on real servers."""

from __future__ import annotations

import signal
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest
from playwright.sync_api import Browser, Page, expect

from tests.browser.browser_support import REPO, Server, demo_server, free_port, wait_until
from tests.browser.conftest import INIT_SCRIPT

pytestmark = pytest.mark.browser
RECORD_DIR = Path(tempfile.mkdtemp(prefix="p3dx-record-page-"))


@pytest.fixture(scope="module")
def server() -> Iterator[Server]:
    """A demo server recording from start into a fresh directory."""
    with demo_server("--no-viser", "--record", str(RECORD_DIR)) as running:
        yield running


def open_page(browser: Browser, url: str) -> tuple[Page, list[str]]:
    """A fresh page on url and the list its uncaught errors go to."""
    context = browser.new_context(viewport={"width": 1280, "height": 900})
    context.add_init_script(INIT_SCRIPT)  # window.__sockets: every WebSocket the page opens
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    page.goto(url)
    return page, errors


def test_record_button_stops_and_starts(browser: Browser, server: Server) -> None:
    assert server.post("/api/mode", {"mode": "run"}).status_code == 200  # odometry to record
    wait_until(lambda: server.http.get("/api/odometry").status_code == 200, 20, "odometry")
    page, errors = open_page(browser, server.base_url + "/")
    button = page.get_by_test_id("record-button")
    indicator = page.get_by_test_id("record-indicator")
    expect(button).to_have_text("Stop recording", timeout=15_000)
    expect(indicator).to_be_visible()
    button.click()
    expect(button).to_have_text("Record", timeout=15_000)
    expect(indicator).to_be_hidden()
    assert server.get("/api/recording")["active"] is False
    wait_until(lambda: page.get_by_test_id("recordings-list").locator("a").count() == 1,
               what="the file listed")
    link = page.get_by_test_id("recordings-list").locator("a").first
    assert link.inner_text().startswith("p3dx-")
    button.click()
    wait_until(lambda: server.get("/api/recording")["active"], what="recording again")
    wait_until(indicator.is_visible, what="the indicator back")
    server.post("/api/recording", {"active": False})
    wait_until(lambda: not server.get("/api/recording")["active"], what="stopped")
    page.context.close()
    assert errors == []


def test_replay_controls(browser: Browser, server: Server) -> None:
    wait_until(lambda: all(item["complete"] for item in server.get("/api/recordings")),
               timeout=20, what="every file finished")
    first = RECORD_DIR / server.get("/api/recordings")[0]["name"]
    port = free_port()
    command = [sys.executable, "-c", "import sys; from p3dx_web.cli import main; sys.exit(main())",
               "--replay", str(first), "--no-viser", "--port", str(port)]
    process = subprocess.Popen(command, cwd=REPO, stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL)
    replay = Server(f"http://127.0.0.1:{port}")
    try:
        wait_until(replay.healthy, 45, "the replay server")
        page, errors = open_page(browser, replay.base_url + "/")
        box, play = page.get_by_test_id("replay"), page.get_by_test_id("replay-play")
        wait_until(box.is_visible, what="the replay controls")
        expect(page.get_by_test_id("record-button")).to_be_hidden()
        # The page says it is a replay, of which file and where, and offers nothing that
        # cannot work on a read-only server; it never opens the teleop socket it refuses.
        driver = page.get_by_test_id("driver-status")
        expect(driver).to_contain_text(f"Replay (read-only) — {first.name} · ", timeout=15_000)
        expect(driver).not_to_contain_text("Offline")
        expect(page.get_by_test_id("mode-value")).to_have_text("replay")
        expect(page.get_by_test_id("connection-banner")).to_be_hidden()
        for hidden in ("mode-config", "mode-run", "estop", "estop-release", "drive-card",
                       "config-robot", "config-led", "calibration", "power-cycle"):
            expect(page.get_by_test_id(hidden)).to_be_hidden()
        # one attempt before the page knows it is a replay, at most; never a reconnect
        teleop_attempts = page.evaluate(
            "window.__sockets.filter((s) => s.url.includes('/ws/teleop')).length")
        assert teleop_attempts <= 1
        assert page.evaluate("window.__sockets.filter((s) => s.url.includes('/ws/odometry'))"
                             ".length") >= 1
        wait_until(lambda: "recorded estimate: x" in page.get_by_test_id("replay-recorded")
                   .inner_text(), what="the recorded estimate beside the replayed one")
        wait_until(lambda: play.inner_text() == "Play", 30, "the replay at its end")
        page.get_by_test_id("replay-seek").fill("0")
        page.get_by_test_id("replay-seek").dispatch_event("change")
        wait_until(lambda: replay.get("/api/replay")["played"] == 0, what="the seek to 0")
        page.get_by_test_id("replay-speed").select_option("5")
        wait_until(lambda: replay.get("/api/replay")["speed"] == 5.0, what="speed 5×")
        play.click()
        wait_until(lambda: replay.get("/api/replay")["played"] > 0, what="playing again")
        wait_until(lambda: not page.get_by_test_id("replay-time").inner_text().startswith("0:00"),
                   what="the time shown moving")
        expect(driver).not_to_contain_text(" · 0:00 /")  # the top bar follows the position
        page.keyboard.press("Space")  # the e-stop key does nothing here (nothing to stop)
        assert replay.http.post("/api/mode", json={"mode": "run"}).status_code == 409
        assert page.evaluate("window.__sockets.filter((s) => s.url.includes('/ws/teleop'))"
                             ".length") == teleop_attempts  # seconds later: none again
        expect(page.get_by_test_id("message")).to_be_hidden()
        page.context.close()
        assert errors == []
    finally:
        replay.http.close()
        process.send_signal(signal.SIGINT)
        process.wait(timeout=15)
