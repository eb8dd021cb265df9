"""Browser-test fixtures: a real `p3dx-web --demo` server subprocess and one headless Chromium."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import pytest
from playwright.sync_api import Browser, Page, Playwright, sync_playwright

from tests.browser.browser_support import Server, demo_server, wait_until

CHROMIUM = Path(os.environ.get("P3DX_CHROMIUM", "/usr/bin/chromium"))
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-dev-shm-usage",
]

# Installed before the page's own scripts: a controllable fake gamepad (window.__fakePad,
# null = none connected) and a switch to make the tab look hidden (window.__setHidden).
INIT_SCRIPT = """
(() => {
  window.__fakePad = null;
  navigator.getGamepads = () => [window.__fakePad, null, null, null];
  window.__makePad = (axes, deadman) => ({
    id: "fake standard gamepad", index: 0, connected: true, mapping: "standard",
    timestamp: performance.now(), axes: axes,
    buttons: Array.from({ length: 17 }, (_, i) => ({
      pressed: i === 4 && deadman, touched: i === 4 && deadman, value: i === 4 && deadman ? 1 : 0,
    })),
  });
  // Every WebSocket the page opens, and how many velocity commands went out on each.
  window.__sockets = [];
  const NativeWebSocket = window.WebSocket;
  window.WebSocket = class extends NativeWebSocket {
    constructor(...args) {
      super(...args);
      this.velocitySends = 0;
      window.__sockets.push(this);
    }
    send(data) {
      if (String(data).includes("linear")) this.velocitySends += 1;
      return super.send(data);
    }
  };
  window.__teleopSocket = () => window.__sockets.filter((s) => s.url.includes("/ws/teleop")).at(-1);
  window.__setHidden = (hidden) => {
    if (hidden) {
      const hide = (name, value) =>
        Object.defineProperty(document, name, { configurable: true, get: () => value });
      hide("visibilityState", "hidden");
      hide("hidden", true);
    } else {
      delete document.visibilityState;
      delete document.hidden;
    }
    document.dispatchEvent(new Event("visibilitychange"));
  };
})();
"""


# Module scope, not session: the demo server, Playwright's event loop and Chromium end with
# the browser modules instead of loading the machine (and the main thread) for the rest.
@pytest.fixture(scope="module")
def server() -> Iterator[Server]:
    """The demo server shared by one module's dashboard tests."""
    with demo_server() as running:
        yield running


@pytest.fixture(scope="module")
def playwright_instance() -> Iterator[Playwright]:
    """The Playwright driver."""
    with sync_playwright() as instance:
        yield instance


@pytest.fixture(scope="module")
def browser(playwright_instance: Playwright) -> Iterator[Browser]:
    """One headless Debian Chromium per module; a missing Chromium is a failure."""
    if not CHROMIUM.exists():
        pytest.fail(
            f"Chromium not found at {CHROMIUM}: install it (apt-get install -y chromium, "
            "which scripts/test.sh does) or set P3DX_CHROMIUM; browser tests cannot run."
        )
    launched = playwright_instance.chromium.launch(
        executable_path=str(CHROMIUM), args=CHROMIUM_ARGS
    )
    yield launched
    launched.close()


@pytest.fixture(scope="module")
def dashboard(browser: Browser, server: Server) -> Iterator[Page]:
    """The dashboard at 1280×800 with the fake-gamepad/visibility init script, once per module."""
    context = browser.new_context(viewport={"width": 1280, "height": 800})
    context.add_init_script(INIT_SCRIPT)
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    page.goto(server.base_url + "/")
    # This page holds the driver's seat (it drives as soon as the robot is in Run).
    page.locator('[data-testid="driver-status"][data-seat="yours"]').wait_for(timeout=20_000)
    yield page
    context.close()
    assert errors == [], f"uncaught errors in the page: {errors}"


@pytest.fixture
def driving(dashboard: Page, server: Server) -> Iterator[Page]:
    """The dashboard ready to drive: e-stop released, Run mode, robot stopped; cleaned up after."""
    server.post("/api/emergency", {"active": False})
    if server.state()["mode"] != "run":
        response = server.post("/api/mode", {"mode": "run"})
        assert response.status_code == 200, (response.text, server.state())
    wait_until(lambda: dashboard.get_by_test_id("mode-value").inner_text() == "run", 10, "run mode")
    # The seat alone is not enough: role "driver" is the page's own canDrive() (its seat, its
    # socket and the server's blocker, polled). A key pressed while the page still holds an
    # older blocker (the e-stop of the test before) is dropped by design and never sent.
    dashboard.locator('[data-testid="driver-status"][data-role="driver"]').wait_for(timeout=20_000)
    wait_until(lambda: server.http.get("/api/odometry").status_code == 200, 20, "odometry")
    wait_until(server.is_stopped, 10, "robot stopped before the test")
    yield dashboard
    dashboard.evaluate("window.__fakePad = null; window.__setHidden(false)")
    for key in ("KeyW", "KeyA", "KeyS", "KeyD", "Shift"):
        dashboard.keyboard.up(key)
    dashboard.mouse.up()
    server.post("/api/emergency", {"active": False})
