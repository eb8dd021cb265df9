"""The record button and the replay controls in real Chromium, on real servers."""

from __future__ import annotations

import signal
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest
from playwright.sync_api import Browser, Page

from tests.browser.browser_support import REPO, Server, demo_server, free_port, wait_until

pytestmark = pytest.mark.browser
RECORD_DIR = Path(tempfile.mkdtemp(prefix="p3dx-record-page-"))


@pytest.fixture(scope="module")
def server() -> Iterator[Server]:
    """A demo server recording from start into a fresh directory."""
    with demo_server("--no-viser", "--record", str(RECORD_DIR)) as running:
        yield running


def open_page(browser: Browser, url: str) -> tuple[Page, list[str]]:
    """A fresh page on url and the list its uncaught errors go to."""
    page = browser.new_context(viewport={"width": 1280, "height": 900}).new_page()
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
    wait_until(lambda: button.inner_text() == "Stop recording", what="the running recording")
    assert indicator.is_visible()
    button.click()
    wait_until(lambda: button.inner_text() == "Record", what="the recording stopped")
    assert not indicator.is_visible() and server.get("/api/recording")["active"] is False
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
        assert not page.get_by_test_id("record-button").is_visible()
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
        assert replay.http.post("/api/mode", json={"mode": "run"}).status_code == 409
        page.context.close()
        assert errors == []
    finally:
        replay.http.close()
        process.send_signal(signal.SIGINT)
        process.wait(timeout=15)
