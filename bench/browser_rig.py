"""The browser rig: a wire-tapped `p3dx-web --demo` child process and the real page in Chromium.

The page gets a probe (an init script, before the page's own scripts) that stamps every
input event (its `timeStamp`, when the browser took the input, and when the page's handler
ran), every teleop WebSocket send (with the event it was sent from, or "timer") and every
e-stop fetch, all as wall-clock ms (`performance.timeOrigin + performance.now()`).
"""

from __future__ import annotations

import os
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .rig import ChildProcess, DemoProcess, enter_run, free_port, wait_for
from .wiretap import WireTap

CHROMIUM = Path(os.environ.get("P3DX_CHROMIUM", "/usr/bin/chromium"))
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                 "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--disable-dev-shm-usage"]

PROBE_SCRIPT = """
(() => {
  const clock = () => performance.timeOrigin + performance.now();
  window.__inputs = [];
  window.__sends = [];
  const types = ["keydown", "keyup", "pointerdown", "pointerrawupdate", "pointermove", "pointerup"];
  for (const type of [...types, "click"]) {
    window.addEventListener(type, (event) => {
      window.__inputs.push({
        type, code: event.code ?? null, handler: clock(), pointerId: event.pointerId ?? null,
        event: performance.timeOrigin + event.timeStamp,
        target: event.target?.closest?.("[data-testid]")?.dataset.testid ?? null,
      });
    }, { capture: true });
  }
  const NativeWebSocket = window.WebSocket;
  window.WebSocket = class extends NativeWebSocket {
    send(data) {
      if (this.url.includes("/ws/teleop")) {
        const cause = window.event?.type ?? "timer";
        window.__sends.push({ stamp: clock(), text: String(data), cause });
      }
      return super.send(data);
    }
  };
  const nativeFetch = window.fetch;
  window.fetch = function (input, init) {
    if (String(input).includes("/api/emergency")) {
      window.__sends.push({ stamp: clock(), text: String(init?.body ?? ""), cause: "fetch" });
    }
    return nativeFetch.apply(this, arguments);
  };
})();
"""


class TappedDemo(DemoProcess):
    """`p3dx-web --demo` under `bench.wiretap` (scene on), its serial writes stamped to a file."""

    def __init__(self, tap: Path, *extra: str) -> None:
        self.tap_path = tap
        args = ["-m", "bench.wiretap", str(tap), "--demo", "--port", "0",
                "--viser-port", str(free_port()), *extra]
        ChildProcess.__init__(self, args)
        self.url = ""


    def runqueue_wait(self) -> float:
        """Seconds the process's threads have spent runnable but waiting for a CPU, so far."""
        total = 0
        for stat in Path(f"/proc/{self.process.pid}/task").glob("*/schedstat"):
            try:
                total += int(stat.read_text().split()[1])
            except (OSError, IndexError, ValueError):
                continue  # a thread that just ended
        return total / 1e9


@dataclass
class ClockCheck:
    """Page clock minus this process's time.time(), in ms, and the uncertainty (half the RTT)."""

    offset_ms: float
    uncertainty_ms: float


def page_clock_offset(page: Any, samples: int = 30) -> ClockCheck:
    """The page's wall clock against time.time(), from the tightest of samples round trips."""
    best: ClockCheck | None = None
    for _ in range(samples):
        before = time.time() * 1e3
        page_now = float(page.evaluate("performance.timeOrigin + performance.now()"))
        after = time.time() * 1e3
        check = ClockCheck(page_now - (before + after) / 2, (after - before) / 2)
        if best is None or check.uncertainty_ms < best.uncertainty_ms:
            best = check
    assert best is not None
    return best


@dataclass
class BrowserRig:
    """A driving page on a tapped demo server: the page, the tap, the server's URL."""

    page: Any
    tap: WireTap
    url: str
    demo: TappedDemo
    cdp: Any

    def mouse(self, kind: str, x: float, y: float, pressed: bool) -> None:
        """A raw CDP mouse event ("mouseMoved", "mousePressed", "mouseReleased").

        Not `page.mouse`: with the button down, Playwright first asks every frame whether a
        drag started, and the scene's frame (busy with software WebGL) answers in 0.3–7 s."""
        event = {"type": kind, "x": x, "y": y, "button": "left" if pressed or kind !=
                 "mouseMoved" else "none", "buttons": 1 if pressed else 0, "clickCount": 1}
        self.cdp.send("Input.dispatchMouseEvent", event)

    def inputs(self) -> list[dict[str, Any]]:
        """Input events the probe stamped since the last call."""
        found: list[dict[str, Any]] = self.page.evaluate("window.__inputs.splice(0)")
        return found

    def sends(self) -> list[dict[str, Any]]:
        """Teleop sends and e-stop fetches the probe stamped since the last call."""
        found: list[dict[str, Any]] = self.page.evaluate("window.__sends.splice(0)")
        return found


def check_chromium() -> None:
    """A missing Chromium is an error, never a silent skip."""
    if not CHROMIUM.exists():
        raise RuntimeError(f"bench: Chromium not found at {CHROMIUM} (apt-get install chromium, "
                           "or set P3DX_CHROMIUM)")


@contextmanager
def browser_rig(poll_hz: float, scene: bool = True) -> Iterator[BrowserRig]:
    """A demo at poll_hz (scene on) in Run, the page driving it in headless Chromium."""
    from playwright.sync_api import sync_playwright

    check_chromium()
    with tempfile.TemporaryDirectory(prefix="p3dx-bench-") as scratch:
        tap_path = Path(scratch) / "wire.tap"
        extra = ["--poll-hz", f"{poll_hz:g}", "--no-foxglove",  # its port may be taken
                 *([] if scene else ["--no-viser"])]
        with TappedDemo(tap_path, *extra) as demo, sync_playwright() as playwright:
            base = demo.wait_ready()
            browser = playwright.chromium.launch(executable_path=str(CHROMIUM),
                                                 args=CHROMIUM_ARGS)
            try:
                context = browser.new_context(viewport={"width": 1280, "height": 800})
                context.add_init_script(PROBE_SCRIPT)
                page = context.new_page()
                page.goto(base + "/")
                page.locator('[data-testid="driver-status"][data-seat="yours"]').wait_for(
                    timeout=30_000)  # this page drives
                if scene:
                    frame = page.get_by_test_id("viser-frame").element_handle().content_frame()
                    frame.wait_for_selector("canvas", timeout=60_000)
                wait_for(lambda: demo_state(base)["mode"] == "config", 30, "config mode")
                enter_run(base)
                page.get_by_test_id("mode-value").get_by_text("run").wait_for(timeout=20_000)
                page.evaluate("document.activeElement?.blur()")  # keys go to the page
                rig = BrowserRig(page, WireTap(tap_path), base, demo,
                                 context.new_cdp_session(page))
                rig.inputs()
                rig.sends()
                yield rig
            finally:
                browser.close()


def demo_state(base: str) -> dict[str, Any]:
    """GET /api/state."""
    import httpx

    state: dict[str, Any] = httpx.get(base + "/api/state", timeout=10).json()
    return state
