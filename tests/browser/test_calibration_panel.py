"""The calibration wizard in real Chromium: squares from the page, results, clusters, apply."""

from __future__ import annotations

import time

import pytest
from playwright.sync_api import Page, expect

from tests.browser.browser_support import Server, wait_until

pytestmark = [pytest.mark.browser, pytest.mark.timeout(900)]


def back_to_run(server: Server) -> None:
    """Run again after a failed run (a stall may have let the board's watchdog stop it)."""
    for _ in range(40):
        state = server.state()
        if state["mode"] == "run" and not state["link"]["stalled"]:
            return
        if state["mode"] == "emergency" or state["emergency"]["latched"]:
            server.post("/api/emergency", {"active": False})
        elif state["mode"] != "run":
            server.post("/api/mode", {"mode": "run"})
        time.sleep(0.25)


def test_the_wizard_drives_squares_shows_the_result_and_applies(driving: Page,
                                                                server: Server) -> None:
    page = driving
    page.get_by_test_id("calibration").locator("summary").click()
    page.get_by_test_id("cal-measure").select_option("truth")  # the demo's ground truth
    page.get_by_test_id("cal-side").fill("0.5")
    page.get_by_test_id("cal-runs").fill("1")
    page.get_by_test_id("cal-start-squares").click()
    wait_until(lambda: server.get("/api/calibration")["state"] in ("driving", "done"), 10,
               "the squares started")
    # The page polls the wizard (0.7 s): wait for it to show what the server already says.
    expect(page.get_by_test_id("cal-step")).to_have_text(
        "UMBmark squares: the robot is driving — keep clear", timeout=15_000)
    expect(page.get_by_test_id("cal-run")).to_contain_text("clockwise")
    expect(page.get_by_test_id("cal-abandon")).to_be_visible()
    message = page.get_by_test_id("cal-message")
    for _ in range(10):  # a run the loaded machine failed is driven again from the page
        state = wait_until(lambda: (s := server.get("/api/calibration"))["state"]
                           in ("done", "run_failed") and s, 120, "the squares driven")
        if state["state"] == "done":
            break
        back_to_run(server)
        page.get_by_test_id("cal-next").click()  # waits for the page to show the button
        wait_until(lambda: server.get("/api/calibration")["state"] != "run_failed"
                   or message.text_content(), 10, "the next run started, or the reason not")
        if server.get("/api/calibration")["state"] == "run_failed":  # refused: why
            print("Next run:", message.text_content())
    assert state["state"] == "done", state
    page.get_by_test_id("cal-result").wait_for(state="visible", timeout=10_000)
    expect(page.get_by_test_id("cal-step")).to_have_text("UMBmark squares: done")
    expect(page.get_by_test_id("cal-emax")).to_have_text(f"{state['result']['e_max_syst']:.4f} m")
    # 2 runs + 2 centres
    expect(page.get_by_test_id("cal-clusters").locator("circle")).to_have_count(4)
    expect(page.get_by_test_id("cal-figures")).to_contain_text("E_b")
    page.get_by_test_id("cal-apply").click()
    wait_until(lambda: "after its next reset" in page.get_by_test_id("cal-applied").text_content(),
               10, "the page says the board gets it after a reset")
    expect(page.get_by_test_id("cal-apply")).to_be_disabled()
