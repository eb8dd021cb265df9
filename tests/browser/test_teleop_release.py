"""A key release reaches the serial port at once, not at the page's next keep-alive tick.

The demo server runs under `bench.wiretap`, which stamps every frame its link writes to the
serial port (wall clock); the page stamps the keyup and every teleop send on the same clock.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from playwright.sync_api import Page

from bench.browser_rig import page_clock_offset
from bench.wiretap import Frame, WireTap
from protocol import MessageType
from tests.browser.browser_support import Server, demo_server, wait_until

pytestmark = pytest.mark.browser
KEEP_ALIVE_MS = 40.0
"""The page's keep-alive period (`TeleopSender`'s default)."""
RELEASES = 6

PROBE = """
(() => {
  const clock = () => performance.timeOrigin + performance.now();
  window.__releases = [];
  window.__teleopSends = [];
  window.addEventListener("keyup", (event) => window.__releases.push(clock()), { capture: true });
  const socket = window.__teleopSocket();
  const send = socket.send.bind(socket);
  socket.send = (data) => {
    const cause = window.event?.type ?? "timer";
    window.__teleopSends.push({ stamp: clock(), text: String(data), cause });
    return send(data);
  };
  // Resolves with the stamp of the next keep-alive (a send no event caused).
  window.__nextKeepAlive = () => new Promise((resolve) => {
    const seen = window.__teleopSends.length;
    const check = () => {
      const fresh = window.__teleopSends.slice(seen).find((s) => s.cause === "timer");
      if (fresh) resolve(fresh.stamp); else setTimeout(check, 0);
    };
    check();
  });
})();
"""


@pytest.fixture(scope="module")
def tap_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Where the server's wiretap writes its stamps."""
    return tmp_path_factory.mktemp("wiretap") / "wire.tap"


@pytest.fixture(scope="module")
def server(tap_path: Path) -> Iterator[Server]:
    """This module's demo server, its serial writes stamped (overrides conftest's `server`)."""
    with demo_server(wiretap=tap_path) as running:
        yield running


def velocities(tap: WireTap, after: float) -> list[Frame]:
    """Run_SetVelocity frames the link wrote at or after `after` (time.time())."""
    tap.poll()
    return [f for f in tap.frames if f.stamp >= after and f.message is not None
            and f.message.type is MessageType.Run_SetVelocity]


def test_key_release_reaches_the_wire_before_the_next_keep_alive_tick(
    driving: Page, server: Server, tap_path: Path
) -> None:
    tap = WireTap(tap_path)
    driving.evaluate("document.activeElement?.blur()")
    driving.evaluate(PROBE)
    offset_s = page_clock_offset(driving).offset_ms / 1e3
    margins: list[float] = []  # ms from the zero on the wire to the tick that would have sent it
    for _ in range(RELEASES):
        driving.keyboard.down("KeyW")
        pressed = driving.evaluate("performance.timeOrigin + performance.now()") / 1e3 - offset_s
        wait_until(lambda p=pressed: any(f.message.linear > 0 for f in velocities(tap, p)),
                   what="the forward command on the wire")
        tick = driving.evaluate("window.__nextKeepAlive()")  # release just after a keep-alive
        driving.keyboard.up("KeyW")
        released = driving.evaluate("window.__releases.at(-1)")
        assert released > tick
        on_wire = (released / 1e3) - offset_s
        zero = wait_until(lambda w=on_wire: next(
            (f for f in velocities(tap, w) if (f.message.linear, f.message.angular) == (0, 0)),
            None), what="the zero command on the wire")
        sends = driving.evaluate("window.__teleopSends.splice(0)")
        stop = next(s for s in sends if s["stamp"] >= released and '"linear":0,' in s["text"])
        ticks = [s["stamp"] for s in sends if s["cause"] == "timer" and s["stamp"] < released]
        last_tick = max(ticks)
        # The page sent the zero from the keyup handler itself, not from its timer.
        assert stop["cause"] == "keyup", sends
        wire_ms = (zero.stamp + offset_s) * 1e3
        assert released <= wire_ms + 1.0  # the clocks agree to well under a millisecond
        margins.append(last_tick + KEEP_ALIVE_MS - wire_ms)
        wait_until(server.is_stopped, what="zero command after releasing W")
    # Waiting for the tick, a zero could never be on the wire before the tick is due; sent at
    # once, it is there well before (one is enough: a loaded machine may delay any single one).
    assert max(margins) > 0, f"ms before the next tick: {margins}"
