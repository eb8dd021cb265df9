"""The page's CPU with the 3D scene on and off, and the demo driven with the page open.

A `p3dx-web --demo` child process (scene server on; its emulator in a process of its own) and
the dashboard in headless Debian Chromium with software WebGL (`--disable-gpu`), as on a
machine without a GPU. CPU is summed over every Chromium process this bench started (browser,
GPU, renderers, the scene's own process), from /proc, over each window:

- still: robot in Run at rest, no input, from 12 s after it stopped (the plots' 10 s window
  has scrolled the drive out);
- driving: W and A held (a circle), the page's teleop keep-alive running;

first with the scene shown, then with the page's "Scene off" control (as a user clicks it).
Then the soak: driving in turns (forward, arcs, stops) with the scene on, counting the link's
stalls and timeouts per exchange. Every figure is from the same run, with the load average
and each window's split by Chromium process kind (the GPU process draws the scene's software
WebGL and composites the page).
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

import httpx

from .browser_rig import CHROMIUM, CHROMIUM_ARGS, check_chromium
from .common import Row
from .rig import DemoProcess, enter_run, wait_for

TICKS = os.sysconf("SC_CLK_TCK")
STILL_SETTLE_S = 12.0
"""s from the robot stopping to a still window: the page's plots show the last 10 s, so until
then they still scroll the drive's trace out (drawing, as they must)."""


def _descendants(root: int) -> list[int]:
    """Every live process under root (by parent pid)."""
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue
        children.setdefault(ppid, []).append(int(entry.name))
    found, todo = [], [root]
    while todo:
        pid = todo.pop()
        for child in children.get(pid, []):
            found.append(child)
            todo.append(child)
    return found


def process_kind(pid: int) -> str:
    """Chromium's name for a process's role: browser, renderer, gpu-process, utility."""
    try:
        words = Path(f"/proc/{pid}/cmdline").read_text().replace("\0", " ").split()
    except OSError:
        return "gone"
    kinds = [word[len("--type="):] for word in words if word.startswith("--type=")]
    return kinds[0] if kinds else "browser"


def chromium_cpu() -> dict[int, float]:
    """User + system CPU seconds of every Chromium process under this one, by pid."""
    found: dict[int, float] = {}
    for pid in _descendants(os.getpid()):
        try:
            if "chrom" not in os.readlink(f"/proc/{pid}/exe"):
                continue
            fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        found[pid] = (int(fields[11]) + int(fields[12])) / TICKS
    return found


def cores_over(seconds: float) -> tuple[float, dict[str, float]]:
    """Chromium's cores over a window, in all and by process kind: per-process CPU sampled
    every 0.25 s and summed, so a process that ends meanwhile (the scene's, when unloaded)
    keeps what it used."""
    last = chromium_cpu()
    kinds = {pid: process_kind(pid) for pid in last}
    used: dict[str, float] = {}
    t0 = time.perf_counter()
    end = t0 + seconds
    while True:
        time.sleep(min(0.25, max(0.0, end - time.perf_counter())))
        now = chromium_cpu()
        for pid, cpu in now.items():
            kind = kinds.setdefault(pid, process_kind(pid))
            used[kind] = used.get(kind, 0.0) + cpu - last.get(pid, 0.0)
        last.update(now)
        if time.perf_counter() >= end:
            elapsed = time.perf_counter() - t0
            by_kind = {kind: value / elapsed for kind, value in used.items()}
            return sum(by_kind.values()), by_kind


def link_counts(http: httpx.Client) -> dict[str, int]:
    """The link's exchange, timeout and stall counters."""
    link = http.get("/api/state").json()["link"]
    return {key: int(link[key]) for key in ("tx_frames", "timeouts", "stalls", "uart_errors")}


def open_page(browser: Any, base: str) -> Any:
    """The dashboard, driving seat taken, scene loaded if on, in Run."""
    context = browser.new_context(viewport={"width": 1280, "height": 800})
    page = context.new_page()
    page.goto(base + "/")
    page.locator('[data-testid="driver-status"][data-seat="yours"]').wait_for(timeout=60_000)
    return page


def scene_on(page: Any, on: bool) -> None:
    """Set the page's scene control as a user would; wait for the canvas when on."""
    state = page.get_by_test_id("viser-frame").get_attribute("data-state")
    if (state != "off") != on:
        # The button's own click handler; not Playwright's click, whose wait for a "stable"
        # element needs the page's animation frames (late by seconds on a loaded machine).
        page.get_by_test_id("scene-toggle").dispatch_event("click")
    if on:
        frame = page.get_by_test_id("viser-frame").element_handle().content_frame()
        frame.wait_for_selector("canvas", timeout=120_000)
        time.sleep(5.0)  # the scene's first frames and uploads settle
    else:
        wait_for(lambda: page.get_by_test_id("viser-frame").get_attribute("src")
                 == "about:blank", 10, "the scene unloaded")
    page.evaluate("document.activeElement?.blur()")


def drive_pattern(page: Any, seconds: float) -> None:
    """Drive in turns for seconds: forward, left arc, right arc, stop (2 s each)."""
    keys = page.keyboard
    steps = (("KeyW",), ("KeyW", "KeyA"), ("KeyW", "KeyD"), ())
    end, k = time.perf_counter() + seconds, 0
    while time.perf_counter() < end:
        held = steps[k % len(steps)]
        for key in held:
            keys.down(key)
        time.sleep(min(2.0, max(0.0, end - time.perf_counter())))
        for key in reversed(held):
            keys.up(key)
        k += 1


Cores = tuple[float, dict[str, float]]


def measure(window: float, soak: float,
            settle: float) -> tuple[dict[str, Cores], dict[str, int], float]:
    """(cores in all and by process kind per window name, soak counter deltas, soak
    seconds); each still window starts settle s after the robot stopped."""
    from playwright.sync_api import sync_playwright

    check_chromium()
    cores: dict[str, Cores] = {}
    with DemoProcess("--no-foxglove") as demo, sync_playwright() as playwright:
        base = demo.wait_ready()
        browser = playwright.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        try:
            with httpx.Client(base_url=base, timeout=10) as http:
                wait_for(lambda: http.get("/api/state").json()["mode"] == "config", 60, "config")
                enter_run(base)
                page = open_page(browser, base)
                page.get_by_test_id("mode-value").get_by_text("run").wait_for(timeout=30_000)
                for on in (True, False):
                    label = "scene on" if on else "scene off"
                    scene_on(page, on)
                    time.sleep(settle)
                    cores[f"{label}, still"] = cores_over(window)
                    keys = page.keyboard
                    keys.down("KeyW")
                    keys.down("KeyA")
                    try:
                        cores[f"{label}, driving"] = cores_over(window)
                    finally:
                        keys.up("KeyA")
                        keys.up("KeyW")
                    time.sleep(2.0)
                scene_on(page, True)
                before, t0 = link_counts(http), time.perf_counter()
                drive_pattern(page, soak)
                seconds = time.perf_counter() - t0
                after = link_counts(http)
        finally:
            browser.close()
    return cores, {k: after[k] - before[k] for k in after}, seconds


def run(quick: bool = False) -> list[Row]:
    """Scene on and off, still and driving; then the soak with the scene on."""
    window, soak = (5.0, 10.0) if quick else (30.0, float(os.environ.get("P3DX_SOAK_S", 600)))
    settle = 1.0 if quick else STILL_SETTLE_S
    load0 = os.getloadavg()[0]
    cores, counts, seconds = measure(window, soak, settle)
    load1 = os.getloadavg()[0]
    rows: list[Row] = []
    for name, (value, by_kind) in cores.items():
        goal = 0.15 if "still" in name else 0.4
        split = ", ".join(f"{kind} {share:.3f}" for kind, share
                          in sorted(by_kind.items(), key=lambda item: -item[1]) if share >= 0.005)
        wait = f"; from {settle:g} s after the robot stopped" if "still" in name else ""
        rows.append(Row(f"page CPU, {name} ({window:g} s)", value, "cores",
                        f"all Chromium processes, software WebGL ({split}){wait}; "
                        f"target ≤ {goal}"))
    exchanges = max(1, counts["tx_frames"])
    rows += [
        Row(f"demo driven {seconds:.0f} s with the page and scene open: stalls",
            counts["stalls"], "count", "target ≤ 0"),
        Row(f"demo driven {seconds:.0f} s: timeouts per exchange", counts["timeouts"] / exchanges,
            "fraction", f"{counts['timeouts']} of {exchanges}; UART errors "
            f"{counts['uart_errors']}; target ≤ 0.001"),
        Row("load average (1 min) at start / end of this bench", load0, "load",
            f"end {load1:.2f}; 2 cores shared with other work"),
    ]
    return rows
