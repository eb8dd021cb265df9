"""The page's words and layout in real Chromium: the LED form, float32 values, the slider's
top, the events of a freshly opened page, the Config button in Run, Cancel's reason, the
plots' gaps and the phone layout. Every check waits for what it asserts."""

from __future__ import annotations

import re
from collections.abc import Iterator

import pytest
from playwright.sync_api import Browser, Page, expect

from tests.browser.browser_support import Server, wait_until
from tests.browser.conftest import INIT_SCRIPT

pytestmark = pytest.mark.browser
TIMEOUT_MS = 15_000


def open_page(browser: Browser, server: Server, width: int = 1280,
              height: int = 800, seat: str = "yours") -> Page:
    """A fresh page, once the server's state and history have arrived (seat: "yours" when it
    drives, "other" when another page does)."""
    context = browser.new_context(viewport={"width": width, "height": height})
    context.add_init_script(INIT_SCRIPT)
    page = context.new_page()
    page.goto(server.base_url + "/")
    page.locator(f'[data-testid="driver-status"][data-seat="{seat}"]').wait_for(timeout=20_000)
    return page


@pytest.fixture
def fresh(browser: Browser, server: Server) -> Iterator[Page]:
    """A page of its own at desktop size, closed after the test."""
    page = open_page(browser, server)
    errors: list[str] = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    yield page
    page.context.close()
    assert errors == []


def test_the_led_form_speaks_volts_and_labels(fresh: Page, server: Server) -> None:
    """First in the module (the demo starts in Config, where the form can be sent)."""
    assert server.state()["mode"] == "config"
    fresh.get_by_test_id("config-led").locator("summary").click()
    red, orange = fresh.get_by_test_id("led-voltage_red"), fresh.get_by_test_id(
        "led-voltage_orange")
    hysteresis = fresh.get_by_test_id("led-voltage_hysteresis")
    result = fresh.get_by_test_id("led-result")
    expect(red).not_to_have_value("", timeout=TIMEOUT_MS)
    kept = red.input_value(), orange.input_value(), hysteresis.input_value()
    red.fill("0")
    fresh.get_by_test_id("led-submit").click()
    expect(result).to_have_text("Not sent — Red below (V): must be above 0 V")
    red.fill(kept[0])
    hysteresis.fill("-0.1")
    fresh.get_by_test_id("led-submit").click()
    expect(result).to_have_text("Not sent — Hysteresis (V): must be 0 V or more")
    hysteresis.fill(kept[2])
    red.fill("13")
    orange.fill("12")
    fresh.get_by_test_id("led-submit").click()
    expect(result).to_contain_text("Red below (13 V) must be lower than Orange below (12 V)")
    assert server.get("/api/config/led")["voltage_red"] != 13.0  # nothing was sent
    red.fill(kept[0])
    orange.fill(kept[1])
    fresh.get_by_test_id("led-submit").click()
    expect(result).to_have_text("Ok")


def test_prefilled_values_are_the_float32_the_board_holds(fresh: Page, server: Server) -> None:
    circumference = server.get("/api/config/robot")["wheel_circumference_left"]
    fresh.get_by_test_id("config-robot").locator("summary").click()
    field = fresh.get_by_test_id("robot-wheel_circumference_left")
    expect(field).not_to_have_value("", timeout=TIMEOUT_MS)
    shown = field.input_value()
    assert len(shown.replace("0.", "", 1)) <= 9, shown  # not 16 digits
    same = fresh.evaluate("([a, b]) => Math.fround(Number(a)) === Math.fround(b)",
                          [shown, circumference])
    assert same, (shown, circumference)


def test_the_speed_slider_reaches_the_limit(fresh: Page, server: Server) -> None:
    limit = server.get("/api/info")["limits"]["max_linear"]
    slider = fresh.get_by_test_id("speed-limit")
    expect(slider).to_have_attribute("max", str(limit), timeout=TIMEOUT_MS)
    slider.focus()
    fresh.keyboard.press("End")
    expect(fresh.get_by_test_id("speed-value")).to_have_text(f"{limit:.2f} m/s")
    assert float(slider.input_value()) == pytest.approx(limit, abs=1e-9)


def test_the_plot_breaks_at_gaps_and_starts_over_after_a_jump_back(fresh: Page) -> None:
    drawn = fresh.evaluate("""async () => {
        const { StripChart } = await import("./plot.js");
        const chart = new StripChart(document.createElement("canvas"), {
            series: [{ name: "measured", color: "#fff" }], gapS: () => 0.5 });
        for (const t of [10, 10.02, 10.04]) chart.push(t, [1]);
        for (const t of [12, 12.02]) chart.push(t, [0]);   // 2 s without data (an e-stop)
        const gap = chart.segments(0).map((s) => s.length);
        chart.push(5, [0.3]);                               // a replay seeked back
        chart.push(5.02, [0.3]);
        chart.draw();
        return { gap, back: chart.segments(0).map((s) => s.map(([t]) => t)) };
    }""")
    assert drawn == {"gap": [3, 2], "back": [[5, 5.02]]}


def test_a_still_chart_is_drawn_once_until_something_moves(fresh: Page) -> None:
    """Flat lines reaching past both edges look the same however far time moves: the chart
    skips their redraw; a new value, a line end in view or a note draws again."""
    seen = fresh.evaluate("""async () => {
        const { StripChart } = await import("./plot.js");
        const canvas = document.createElement("canvas");
        canvas.style.width = "300px";
        canvas.style.height = "80px";
        document.body.append(canvas);
        let clears = 0;
        const ctx = canvas.getContext("2d");
        const clear = ctx.clearRect.bind(ctx);
        ctx.clearRect = (...a) => { clears += 1; clear(...a); };
        const chart = new StripChart(canvas, {
            series: [{ name: "commanded" }, { name: "measured" }], gapS: () => 0.5 });
        const draws = () => { const before = clears; chart.draw(); return clears - before; };
        const seen = {};
        chart.push(0, [0, 0]);
        seen.start = draws();
        chart.push(0.02, [0, 0]);
        seen.leftEndInView = draws();
        let t = 0.02;
        while (t < 12) { t += 0.02; chart.push(t, [0, 0]); }
        seen.flatFirst = draws();
        chart.push(t + 0.02, [0, 0]);
        seen.flatAgain = draws();
        chart.push(t + 0.04, [0, 0.1]);
        seen.moved = draws();
        t += 0.04;
        while (t < 25) { t += 0.02; chart.push(t, [0, 0.1]); }
        seen.flatAgainAfterMoving = draws();
        t += 0.02;
        chart.push(t, [0, 0.1]);
        seen.stillAfterMoving = draws();
        chart.advanceTo(t, "held");                         // a note, time unmoved
        seen.note = draws();
        chart.advanceTo(t, "held");
        seen.sameNote = draws();
        canvas.style.width = "320px";                       // the page's layout changed
        chart.advanceTo(t, "held");
        seen.resized = draws();
        chart.advanceTo(t + 1, "no data for 1.0 s");        // the line end comes into view
        seen.lineEndInView = draws();
        canvas.remove();
        return seen;
    }""")
    assert seen == {"start": 1, "leftEndInView": 1, "flatFirst": 1, "flatAgain": 0,
                    "moved": 1, "flatAgainAfterMoving": 1, "stillAfterMoving": 0,
                    "note": 1, "sameNote": 0, "resized": 1, "lineEndInView": 1}


def test_a_fresh_page_shows_the_history_newest_first(browser: Browser, server: Server) -> None:
    assert server.post("/api/mode", {"mode": "run"}).status_code == 200
    assert server.post("/api/emergency", {"active": True}).status_code == 200
    assert server.post("/api/emergency", {"active": False}).status_code == 200
    wait_until(lambda: server.state()["mode"] == "run", what="back in Run")
    page = open_page(browser, server)
    try:
        items = page.get_by_test_id("event-list").locator("li span")
        expect(items.first).to_have_text("Connected to the server", timeout=TIMEOUT_MS)
        texts = items.all_inner_texts()
        wanted = ["E-stop released", "E-stop latched by a REST client", "Mode config → run",
                  "Robot link up"]
        positions = [texts.index(text) for text in wanted]
        assert positions == sorted(positions), texts  # newest first, the link up oldest
        stamps = page.get_by_test_id("event-list").locator("li time").all_inner_texts()
        assert stamps == sorted(stamps, reverse=True), stamps
    finally:
        page.context.close()


def test_config_in_run_points_to_the_power_cycle_button(fresh: Page, server: Server) -> None:
    wait_until(lambda: server.state()["mode"] == "run", what="Run (the test before)")
    expect(fresh.get_by_test_id("mode-value")).to_have_text("run", timeout=TIMEOUT_MS)
    fresh.get_by_test_id("mode-config").click()
    toast = fresh.get_by_test_id("message")
    expect(toast).to_contain_text("press Power-cycle (next to Run)", timeout=TIMEOUT_MS)
    assert "/api/" not in toast.inner_text() and "POST" not in toast.inner_text()
    expect(fresh.get_by_test_id("config-note")).to_contain_text("Power-cycle, next to Run")
    expect(fresh.get_by_test_id("event-list").locator("li span").first).to_contain_text(
        "press Power-cycle")


def test_cancel_says_it_came_from_a_dashboard(fresh: Page, server: Server) -> None:
    server.post("/api/emergency", {"active": False})
    wait_until(lambda: server.state()["mode"] == "run", what="Run")
    answer = server.post("/api/motion", {"kind": "drive", "distance": 5.0})
    assert answer.status_code == 202, answer.text
    expect(fresh.get_by_test_id("motion-state")).to_have_text("running", timeout=TIMEOUT_MS)
    fresh.get_by_test_id("motion-cancel").click()
    expect(fresh.get_by_test_id("motion-reason")).to_have_text("cancelled from a dashboard",
                                                                timeout=TIMEOUT_MS)
    assert server.get("/api/motion")["reason"] == "cancelled from a dashboard"
    wait_until(server.is_stopped, what="zero after Cancel")
    # A page opened now does not show the motion that had ended before it.
    other = open_page(fresh.context.browser, server, seat="other")  # type: ignore[arg-type]
    try:
        expect(other.get_by_test_id("readout-x")).not_to_have_text("–", timeout=TIMEOUT_MS)
        expect(other.get_by_test_id("motion-panel")).to_be_hidden()
    finally:
        other.context.close()
    # This one stops showing it after a power cycle (the board is back in Config).
    server.post("/api/motion", {"kind": "drive", "distance": 5.0})
    expect(fresh.get_by_test_id("motion-state")).to_have_text("running", timeout=TIMEOUT_MS)
    server.http.delete("/api/motion")
    expect(fresh.get_by_test_id("motion-state")).to_have_text("cancelled", timeout=TIMEOUT_MS)
    assert server.post("/api/demo/power-cycle", {}).status_code == 200
    expect(fresh.get_by_test_id("mode-value")).to_have_text("config", timeout=TIMEOUT_MS)
    expect(fresh.get_by_test_id("motion-panel")).to_be_hidden(timeout=2_000)


def boxes_overlap(a: dict[str, float], b: dict[str, float]) -> bool:
    return not (a["x"] + a["width"] <= b["x"] or b["x"] + b["width"] <= a["x"]
                or a["y"] + a["height"] <= b["y"] or b["y"] + b["height"] <= a["y"])


def test_at_390_px_toast_legend_and_hint_do_not_overlap(browser: Browser,
                                                         server: Server) -> None:
    if server.state()["mode"] != "config":  # the hint below is Config's
        assert server.post("/api/demo/power-cycle", {}).status_code == 200
        wait_until(lambda: server.state()["mode"] == "config", what="Config")
    page = open_page(browser, server, width=390, height=844)
    try:
        legend, hint = page.get_by_test_id("scene-legend"), page.get_by_test_id("mode-hint")
        expect(legend).to_be_visible(timeout=TIMEOUT_MS)
        expect(hint).to_have_text(re.compile("Config mode"), timeout=TIMEOUT_MS)
        page.evaluate("""() => { const t = document.querySelector('[data-testid=message]');
            t.textContent = 'Config: this firmware cannot leave Run without a reset — press '
              + 'Power-cycle (next to Run) to reset the board, then configure before Run.';
            t.hidden = false; }""")
        toast = page.get_by_test_id("message")
        expect(toast).to_be_visible()
        placed = {name: locator.bounding_box() for name, locator in
                  (("toast", toast), ("legend", legend), ("hint", hint),
                   ("scene", page.locator(".scene")))}
        for first, second in (("toast", "legend"), ("toast", "hint"), ("legend", "hint")):
            assert not boxes_overlap(placed[first], placed[second]), (first, second, placed)
        scene = placed["scene"]
        for name in ("toast", "legend", "hint"):  # inside the scene, not over the panel
            box = placed[name]
            assert scene["y"] <= box["y"] and box["y"] + box["height"] <= scene["y"] + scene[
                "height"], (name, placed)
        assert placed["legend"]["x"] > scene["x"] + 50  # clear of the scene's axis gizmo
        page.get_by_test_id("calibration").locator("summary").click()
        expect(page.get_by_test_id("cal-download")).to_be_visible()
        # "Next run" shows between runs only: shown here for one measurement, in one go
        lines = page.get_by_test_id("cal-next").evaluate("""(button) => {
            button.hidden = false;
            const range = document.createRange();
            range.selectNodeContents(button);
            const lines = range.getClientRects().length;  // one rectangle per line of text
            button.hidden = true;
            return lines;
        }""")
        assert lines == 1, lines  # "Next run" not wrapped
    finally:
        page.context.close()
