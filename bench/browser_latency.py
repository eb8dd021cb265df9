"""Input → wire from the browser: the real page in Chromium to the frame leaving the serial port.

A `p3dx-web --demo` child process with the 3D scene on (under `bench.wiretap`, which stamps
each frame the link writes to its port) and the dashboard in headless Chromium (the scene's
iframe loaded, as a user has it). Each input is real (Playwright's keyboard and mouse, so
the page's own handlers run), and its start is the event's `timeStamp` in the page: when the
browser took the input. Its end is the first matching frame the link wrote after it: a
Run_SetVelocity that carries the change, or Emergency_Begin. Both clocks are the machine's
wall clock (`performance.timeOrigin + performance.now()` and `time.time()`); their offset is
measured by round trips and taken out. The kinds take turns, at random phases of the page's
40 ms keep-alive, and each waits for its frame before the next input.

The split in the p99 rows says where the time went (each segment's own p99): "page" = event
→ the page's handler, "send" = handler → the WebSocket send (or e-stop fetch), "net" = send
→ the server's handler got it, "link" = server → the frame at the port.
"""

from __future__ import annotations

import random
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import httpx

from protocol import Message, MessageType

from .browser_rig import BrowserRig, browser_rig, page_clock_offset
from .common import Row, percentile
from .rig import wait_for

EXCHANGE_MS = 2 * 41 * 10 / 115200 * 1e3
"""One request/answer exchange on the line at 115200 baud: 7.12 ms."""
TARGET_RATIO = (EXCHANGE_MS + 5.0) / EXCHANGE_MS
"""The issue's target: p99 ≤ one exchange + 5 ms."""
Match = Callable[[Message], bool]
MOVES = ("pointerrawupdate", "pointermove")
"""A joystick move is whichever of these the page sees first (rawupdate: not frame-aligned)."""


def _velocity(test: Callable[[float, float], bool]) -> Match:
    return lambda m: m.type is MessageType.Run_SetVelocity and test(m.linear, m.angular)


FORWARD = _velocity(lambda lin, ang: lin > 0 and ang == 0)
TURNING = _velocity(lambda lin, ang: ang > 0)
STOPPED = _velocity(lambda lin, ang: lin == 0 and ang == 0)
ESTOP: Match = lambda m: m.type is MessageType.Emergency_Begin  # noqa: E731


@dataclass
class Sample:
    """One input's path in ms: total and its segments (NaN where a stamp was not found)."""

    total: float
    page: float
    send: float
    net: float
    link: float


@dataclass
class Tally:
    """Samples per kind, and how many inputs never reached the wire."""

    samples: dict[str, list[Sample]] = field(default_factory=dict)
    lost: list[str] = field(default_factory=list)


class Driver:
    """Performs inputs on the page and times each to its frame at the port."""

    def __init__(self, rig: BrowserRig, rng: random.Random) -> None:
        self.rig = rig
        self.rng = rng
        self.offset_ms = page_clock_offset(rig.page).offset_ms
        self.tally = Tally()

    def step(self, kind: str | None, act: Callable[[], Any], event: str, match: Match,
             code: str | None = None) -> None:
        """Do act, find its input event and the first matching frame written after it."""
        tap = self.rig.tap
        tap.poll()
        mark = len(tap.frames)
        act()
        types = MOVES if event == "pointermove" else (event,)
        entry = wait_for(lambda: min((e for e in self.rig.inputs() if e["type"] in types
                                      and (code is None or e["code"] == code)),
                                     key=lambda e: e["event"], default=None),
                         5.0, f"the page's {event} event")
        start = (entry["event"] - self.offset_ms) / 1e3
        try:
            frame = wait_for(lambda: self._frame(mark, match), 10.0, f"{kind or event} frame")
        except RuntimeError:
            self.tally.lost.append(kind or event)
            return
        time.sleep(self.rng.uniform(0.03, 0.09))  # a random phase of the keep-alive
        if kind is None:
            return
        sample = self._sample(entry, start, frame.stamp, estop=match is ESTOP)
        self.tally.samples.setdefault(kind, []).append(sample)

    def _frame(self, mark: int, match: Match) -> Any:
        self.rig.tap.poll()
        for frame in self.rig.tap.frames[mark:]:
            if frame.message is not None and match(frame.message):
                return frame
        return None

    def _sample(self, entry: dict[str, Any], start: float, wire: float, estop: bool) -> Sample:
        """The total and its split; the stamps come from the page probe and the tap."""
        to_py = lambda ms: (ms - self.offset_ms) / 1e3  # noqa: E731
        handler = to_py(entry["handler"])
        sends = [s for s in self.rig.sends() if to_py(s["stamp"]) >= handler - 1e-4]
        sent = next((s for s in sends if (s["cause"] == "fetch") == estop), None)
        nan = float("nan")
        send_t = to_py(sent["stamp"]) if sent else nan
        tap = self.rig.tap
        if sent is None:
            received = nan
        elif estop:
            received = next((t for t in tap.estops if t >= send_t - 1e-3), nan)
        else:
            received = next((t for t, text in tap.teleop
                             if t >= send_t - 1e-3 and text == sent["text"]), nan)
        ms = lambda a, b: (b - a) * 1e3  # noqa: E731
        return Sample(ms(start, wire), ms(start, handler), ms(handler, send_t),
                      ms(send_t, received), ms(received, wire))

    # ---- the input kinds ----

    def keyboard(self) -> None:
        """W (press), A (change), A up (change), W up (release)."""
        keys = self.rig.page.keyboard
        self.step("key press", lambda: keys.down("KeyW"), "keydown", FORWARD, "KeyW")
        self.step("key change", lambda: keys.down("KeyA"), "keydown", TURNING, "KeyA")
        self.step("key change", lambda: keys.up("KeyA"), "keyup", FORWARD, "KeyA")
        self.step("key release", lambda: keys.up("KeyW"), "keyup", STOPPED, "KeyW")

    def joystick(self) -> None:
        """Down at the centre, move up (move), move up-left (change), let go (release)."""
        rig = self.rig
        x, y, reach = pad_geometry(rig)
        rig.mouse("mouseMoved", x, y, False)
        self.step(None, lambda: rig.mouse("mousePressed", x, y, True), "pointerdown", STOPPED)
        self.step("joystick move", lambda: rig.mouse("mouseMoved", x, y - reach, True),
                  "pointermove", FORWARD)
        self.step("joystick change", lambda: rig.mouse("mouseMoved", x - reach, y - reach, True),
                  "pointermove", TURNING)
        self.step("joystick release", lambda: rig.mouse("mouseReleased", x - reach, y - reach,
                                                        True), "pointerup", STOPPED)

    def estop(self, http: httpx.Client) -> None:
        """The E-STOP button and Space, each released over REST before the next input."""
        page = self.rig.page
        button = page.get_by_test_id("estop")
        for kind, act, event, code in (
            ("e-stop button", button.click, "click", None),
            ("e-stop Space", lambda: page.keyboard.press("Space"), "keydown", "Space"),
        ):
            self.step(kind, act, event, ESTOP, code)
            release(http, page)


def release(http: httpx.Client, page: Any) -> None:
    """Release the e-stop over REST; back in Run and the page no longer in emergency."""
    for _ in range(5):
        if http.post("/api/emergency", json={"active": False}).is_success:
            break
    wait_for(lambda: http.get("/api/state").json()["mode"] == "run", 30, "Run after release")
    page.wait_for_function("!document.body.classList.contains('in-emergency')", timeout=30_000)
    # The page drives only once it has seen Run again (the state message can come later).
    page.get_by_test_id("mode-value").get_by_text("run", exact=True).wait_for(timeout=30_000)
    page.evaluate("document.activeElement?.blur()")


def pad_geometry(rig: BrowserRig) -> tuple[float, float, float]:
    """The joystick's centre (x, y) and a quarter of its width, in page pixels."""
    box = rig.page.get_by_test_id("joystick").bounding_box()
    return box["x"] + box["width"] / 2, box["y"] + box["height"] / 2, box["width"] / 4


def drag_rate(rig: BrowserRig, moves: int) -> tuple[dict[str, int], int, float]:
    """A joystick drag of many moves, back to back: (events by type, teleop sends, seconds)."""
    x, y, reach = pad_geometry(rig)
    rig.mouse("mouseMoved", x, y, False)
    rig.mouse("mousePressed", x, y, True)
    rig.inputs()
    rig.sends()
    start = time.perf_counter()
    for k in range(moves):
        rig.mouse("mouseMoved", x + reach * ((k % 10) / 5 - 1), y - reach, True)
    seconds = time.perf_counter() - start
    events = rig.inputs()
    sends = sum(1 for s in rig.sends() if s["cause"] in MOVES)
    rig.mouse("mouseReleased", x, y - reach, True)
    time.sleep(0.1)
    return {kind: sum(1 for e in events if e["type"] == kind) for kind in MOVES}, sends, seconds


BURST_SCRIPT = """
async ([pointerId, count]) => {
  // Joystick moves at 1 kHz (a fast mouse), as events of the kind the page listens to.
  const pad = document.querySelector('[data-testid="joystick"]');
  const rect = pad.getBoundingClientRect();
  const type = "onpointerrawupdate" in window ? "pointerrawupdate" : "pointermove";
  const channel = new MessageChannel();
  const yieldNow = () => new Promise((resolve) => {
    channel.port1.onmessage = () => resolve();
    channel.port2.postMessage(0);
  });
  const before = window.__sends.length;
  const start = performance.now();
  for (let k = 0; k < count; k++) {
    while (performance.now() < start + k) await yieldNow();
    const x = rect.left + rect.width * (0.3 + 0.4 * ((k % 20) / 20));
    pad.dispatchEvent(new PointerEvent(type, { pointerId, clientX: x, bubbles: true,
      clientY: rect.top + rect.height * 0.3 }));
  }
  await new Promise((resolve) => setTimeout(resolve, 20));  // a trailing send may follow
  const seconds = (performance.now() - start) / 1000;
  return [window.__sends.length - before, seconds];
}
"""


def burst_rate(rig: BrowserRig, moves: int) -> tuple[float, float]:
    """Joystick moves at 1 kHz while held: (teleop sends per second, moves per second)."""
    x, y, _ = pad_geometry(rig)
    rig.mouse("mouseMoved", x, y, False)
    rig.mouse("mousePressed", x, y, True)
    down = wait_for(lambda: next((e for e in rig.inputs() if e["type"] == "pointerdown"), None),
                    10.0, "pointerdown")
    sends, seconds = rig.page.evaluate(BURST_SCRIPT, [down["pointerId"], moves])
    rig.mouse("mouseReleased", x, y, True)
    time.sleep(0.1)
    rig.sends()
    return sends / seconds, moves / seconds


def measure(poll_hz: float, rounds: int, seed: int) -> tuple[Tally, list[Row]]:
    """rounds of every kind at poll_hz; extra rows (clock, drag)."""
    with browser_rig(poll_hz) as rig, httpx.Client(base_url=rig.url, timeout=10) as http:
        driver = Driver(rig, random.Random(seed))
        first = page_clock_offset(rig.page)
        waited, cpu, began = rig.demo.runqueue_wait(), rig.demo.cpu_seconds(), time.perf_counter()
        for _ in range(rounds):
            driver.keyboard()
            driver.joystick()
            driver.estop(http)
        elapsed = time.perf_counter() - began
        waited, cpu = rig.demo.runqueue_wait() - waited, rig.demo.cpu_seconds() - cpu
        last = page_clock_offset(rig.page)
        drag_moves = 20 if rounds < 10 else 200
        moved, sends, seconds = drag_rate(rig, drag_moves)
        burst_sends, burst_moves = burst_rate(rig, 100 if rounds < 10 else 1000)
    label = f"@ {poll_hz:g} Hz"
    rows = [
        Row(f"{label}: page clock − server clock", last.offset_ms, "ms",
            f"±{last.uncertainty_ms:.2f}; {first.offset_ms:+.3f} at the start (drift)"),
        Row(f"{label}: joystick drag, teleop sends per mouse move", sends / drag_moves, "ratio",
            f"{drag_moves} moves back to back in {seconds:.2f} s: {sends / seconds:.0f} sends/s; "
            f"page events {moved}"),
        Row(f"{label}: joystick moves at 1 kHz, teleop sends per second", burst_sends, "msg/s",
            f"{burst_moves:.0f} moves/s dispatched in the page; at most 1 / 8 ms + the 25 Hz "
            "keep-alive expected"),
        Row(f"{label}: inputs whose frame never came (10 s)", len(driver.tally.lost), "count",
            "should be 0; " + (", ".join(driver.tally.lost) or "none")),
        Row(f"{label}: server threads runnable but waiting for a CPU", waited / elapsed * 1e3,
            "ms per s", f"/proc schedstat, all threads; the server itself used "
            f"{cpu / elapsed:.2f} cores: other load on the machine delays it"),
    ]
    return driver.tally, rows


def _p99(values: list[float]) -> float:
    finite = [v for v in values if v == v]
    return percentile(finite, 99) if finite else float("nan")


def kind_rows(label: str, kind: str, samples: list[Sample]) -> list[Row]:
    """p50 and p99 of one kind, as ratios to one exchange; p99's split in its note."""
    totals = [s.total for s in samples]
    p50, p99 = percentile(totals, 50), percentile(totals, 99)
    split = ", ".join(f"{name} {_p99([getattr(s, name) for s in samples]):.1f}"
                      for name in ("page", "send", "net", "link"))
    return [
        Row(f"{kind} {label}: p50 / one exchange", p50 / EXCHANGE_MS, "ratio",
            f"{p50:.2f} ms, n={len(totals)}"),
        Row(f"{kind} {label}: p99 / one exchange", p99 / EXCHANGE_MS, "ratio",
            f"{p99:.2f} ms (max {max(totals):.1f}); p99 split ms: {split}; "
            f"target ≤ {TARGET_RATIO:.3f}"),
    ]


def run(quick: bool = False) -> list[Row]:
    """Issue 19: every kind at the default poll rate (50 Hz) and at 100 Hz."""
    rounds = 3 if quick else 200
    rows: list[Row] = [Row("one exchange at 115200 baud (2 × 41 bytes)", EXCHANGE_MS, "ms",
                           "the ratios' unit")]
    for seed, hz in enumerate((50.0, 100.0)):
        tally, extra = measure(hz, rounds, seed)
        for kind, samples in tally.samples.items():
            rows += kind_rows(f"@ {hz:g} Hz", kind, samples)
        rows += extra
    return rows
