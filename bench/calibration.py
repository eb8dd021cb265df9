"""Odometry calibration on the demo: E_max,syst before and after UMBmark (ratio, target ≤ 0.1).

`p3dx-web --demo` as a child process (real pty, real time) whose emulated robot has a 5 %
wider true baseline and a 1 % larger right wheel than its profile says, slip noise on, and
(full run) a profile that sets the left encoder as if it counted ×4: the wheel check first,
then the squares measured from the ground truth, apply, the board's power cycle, and the
same squares again. Full: L = 2 m (the default side), 2 runs per direction (5 is the default;
on this shared machine every run that loses a status answer is driven again, and 2 m squares
lose some often); quick: one 0.3 m square each way, no wheel check or verification.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx

from p3dx_web.control.profile import DEMO_PROFILE_PATH

from .common import Row
from .rig import DemoProcess, back_to_run, enter_run

CIRCUMFERENCE = 0.6126105674500097
PHYSICS = f"""[emulator]
true_baseline = {0.33 * 1.05!r}
true_wheel_circumference_left = {CIRCUMFERENCE!r}
true_wheel_circumference_right = {CIRCUMFERENCE * 1.01!r}
slip_noise = 0.02
seed = 5
"""


def wait_state(client: httpx.Client, until: str, timeout: float) -> tuple[dict[str, Any], int]:
    """Poll until the procedure reaches until; failed runs (a loaded machine) are repeated."""
    deadline, repeats = time.monotonic() + timeout, 0
    while time.monotonic() < deadline:
        state = client.get("/api/calibration").json()
        if state["state"] == until:
            return state, repeats
        if state["state"] == "run_failed":
            repeats += 1
            if repeats > 60:
                raise RuntimeError(f"bench: calibration keeps failing: {state['reason']}")
            print(f"bench: calibration: repeating ({state['reason']})", file=sys.stderr)
            back_to_run(client)
            client.post("/api/calibration/next")
        time.sleep(0.3)
    raise RuntimeError(f"bench: calibration not {until} after {timeout} s")




def power_cycle(client: httpx.Client, url: str) -> None:
    """Reset the emulated board; it takes the profile in Config; then Run."""
    client.post("/api/demo/power-cycle").raise_for_status()
    for _ in range(100):
        state = client.get("/api/state").json()
        if state["mode"] == "config" and state["configured"]:
            break
        time.sleep(0.1)
    enter_run(url)
    time.sleep(0.5)


def squares(client: httpx.Client, side: float, runs: int) -> tuple[dict[str, Any], int]:
    """One UMBmark run set, measured from the ground truth."""
    answer = client.post("/api/calibration", json={"side": side, "runs": runs,
                                                   "measure": "truth"})
    answer.raise_for_status()
    return wait_state(client, "done", 600.0 * runs * side + 300.0)


def redone(state: dict[str, Any]) -> int:
    """Attempts beyond one per run (runs that lost answers are driven again by themselves)."""
    return sum(r["attempts"] - 1 for r in state["runs"])


def run(quick: bool = False) -> list[Row]:
    """Wheel check, squares, apply, reset, squares again (quick: one small square set)."""
    side, runs = (0.3, 1) if quick else (2.0, 2)
    with tempfile.TemporaryDirectory() as tmp:
        profile, physics = Path(tmp) / "robot.toml", Path(tmp) / "physics.toml"
        text = DEMO_PROFILE_PATH.read_text()
        if not quick:
            text = text.replace("ticks_per_revolution_left = 38300",
                                "ticks_per_revolution_left = 76600")
        profile.write_text(text)
        physics.write_text(PHYSICS)
        with DemoProcess("--profile", str(profile), "--demo-profile", str(physics), "--no-foxglove",
                         viser=False) as demo:
            url = demo.wait_ready()
            enter_run(url)
            with httpx.Client(base_url=url, timeout=10) as client:
                rows: list[Row] = []
                if not quick:
                    client.post("/api/calibration/wheel-check",
                                json={"distance": 1.0, "measure": "truth"}).raise_for_status()
                    state, _ = wait_state(client, "done", 120.0)
                    wheel = state["wheel_check"]
                    suggested = wheel["left"]["suggested"]
                    rows.append(Row("wheel check: left encoder / its setting",
                                    wheel["left"]["ratio"], "ratio",
                                    f"×2 counted where ×4 was set; set {suggested}"))
                    power_cycle(client, url)
                before, _ = squares(client, side, runs)
                result = before["result"]
                client.post("/api/calibration/apply").raise_for_status()
                rows += [
                    Row(f"E_max,syst before (L = {side:g} m, {runs} runs each way)",
                        result["e_max_syst"] * 1000, "mm", "configured geometry"),
                    Row("estimated E_b (true 1.05)", result["e_b"], "ratio", "baseline scale"),
                    Row("estimated E_d (true 1.01)", result["e_d"], "ratio", "D_R / D_L"),
                ]
                if quick:
                    return rows
                power_cycle(client, url)
                after, _ = squares(client, side, runs)
                e_after = after["result"]["e_max_syst"]
                rows += [
                    Row("E_max,syst after (corrected geometry, board reset)", e_after * 1000,
                        "mm", "same squares"),
                    Row("E_max,syst after / before", e_after / result["e_max_syst"], "ratio",
                        "slip noise 0.02; target ≤ 0.1"),
                    Row("runs failed and driven again (loaded machine)",
                        redone(before) + redone(after), "runs",
                        "a stall, an odometry gap or a lost status answer fails a run"),
                ]
                return rows


if __name__ == "__main__":
    for row in run(quick="--quick" in sys.argv):
        print(f"{row.name}: {row.value:.4g} {row.unit} {row.note}")
