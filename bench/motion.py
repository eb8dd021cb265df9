"""Motions run by the server: final error against the demo's ground truth, time against ideal.

`p3dx-web --demo` as a child process (real pty, real time); each motion is one POST, then
GET until it ends and the robot has come to rest. Errors: the server's own estimate against
the goal, and the emulator's true pose against the goal (the odometry reset before each
motion puts both in one frame). Time: the plan's rest-to-rest duration under the server's
velocity and acceleration limits (`ideal_time`) over the motion's measured duration. Last,
the square of `examples/02_motions.py` (motions) against `examples/01_drive_square.py`
(velocities timed over HTTP), both closing on the true pose.
"""

from __future__ import annotations

import math
import subprocess
import sys
import time
from typing import Any

import httpx

from p3dx_web.core.settings import Settings
from p3dx_web.core.types import Pose
from p3dx_web.motion.pursuit import FollowPath
from p3dx_web.motion.runner import server_limits

from .common import Row
from .rig import ROOT, DemoProcess, back_to_run, enter_run

Triple = tuple[float, float, float]
PATH = [[0.8, 0.0], [0.8, 0.6], [0.2, 0.9], [0.0, 0.0]]


def poses(client: httpx.Client) -> tuple[Triple, Triple]:
    """(the server's estimate, the demo's ground truth), both in the odom frame."""
    state = client.get("/api/state").json()
    pose, truth = state["odometry"]["pose"], state["truth"]
    return (pose["x"], pose["y"], pose["theta"]), (truth["x"], truth["y"], truth["theta"])


ATTEMPTS = 5
"""A loaded machine starves the demo's emulator thread: a motion may fail for a stalled link
or an odometry gap (as it should); it is then tried again, and the retries are reported."""




def run_motion(client: httpx.Client, body: dict[str, Any]) -> tuple[dict[str, Any], list[str]]:
    """Reset the odometry to the origin, run body until it ends done; (status, failures)."""
    failures: list[str] = []
    for _ in range(ATTEMPTS):
        assert client.post("/api/odometry/reset", json={}).is_success
        time.sleep(0.1)
        back_to_run(client)
        answer = client.post("/api/motion", json=body)
        if answer.status_code != 202:
            raise RuntimeError(f"bench: motion refused: {answer.text}")
        deadline = time.monotonic() + 60
        while (status := client.get("/api/motion").json())["state"] == "running":
            if time.monotonic() > deadline:
                raise RuntimeError("bench: motion did not end")
            time.sleep(0.02)
        time.sleep(0.3)
        if status["state"] == "done":
            return dict(status), failures
        failures.append(str(status["reason"]))
    raise RuntimeError(f"bench: motion failed {ATTEMPTS} times: {failures}")


def errors(goal: Triple, pose: Triple, heading: bool) -> tuple[float, float]:
    """Position error (mm) and heading error (°, or 0 when the goal has none)."""
    distance = math.hypot(pose[0] - goal[0], pose[1] - goal[1]) * 1000
    angle = abs(math.degrees(math.remainder(pose[2] - goal[2], math.tau))) if heading else 0.0
    return distance, angle


def motion_rows(client: httpx.Client, name: str, body: dict[str, Any], goal: Triple,
                heading: bool = True) -> list[Row]:
    """Rows for one motion: errors by the estimate and against the truth, time ratio."""
    status, failures = run_motion(client, body)
    estimate, truth = poses(client)
    est_mm, est_deg = errors(goal, estimate, heading)
    true_mm, true_deg = errors(goal, truth, heading)
    ratio = status["ideal_time"] / status["elapsed"]
    rows = [
        Row(f"{name}: error against ground truth", true_mm, "mm",
            f"heading {true_deg:.2f}°; by the server's estimate {est_mm:.1f} mm, "
            f"{est_deg:.2f}°"),
        Row(f"{name}: ideal time / time", ratio, "ratio",
            f"{status['elapsed']:.2f} s against {status['ideal_time']:.2f} s; target ≥ 0.85"),
    ]
    if failures:
        rows.append(Row(f"{name}: attempts that failed first", len(failures), "count",
                        "; ".join(sorted(set(failures)))))
    if body["kind"] == "path":
        plan = FollowPath([(x, y) for x, y in body["waypoints"]], server_limits(Settings()))
        plan.step(Pose(0.0, 0.0, 0.0), 0.0)
        stop_and_turn = plan.stop_and_turn_time(0.0)
        worst = max(status["closest"]) * 1000
        rows[1] = Row(f"{name}: ideal time / time", ratio, "ratio",
                      f"{status['elapsed']:.2f} s against {status['ideal_time']:.2f} s "
                      "(its length at the limits, corners free: a bound no robot reaches)")
        rows += [Row(f"{name}: stop-and-turn plan / time", stop_and_turn / status["elapsed"],
                     "ratio", f"turn, drive, stop at each waypoint: {stop_and_turn:.2f} s at the "
                              "same limits; target ≥ 0.85"),
                 Row(f"{name}: farthest from a waypoint", worst, "mm",
                     "closest approach, the worst of the four (estimate)")]
    return rows


def square_closure(url: str, script: str, *extra: str) -> float:
    """Run an example's square against the demo; how far the true pose ends from its start."""
    with httpx.Client(base_url=url, timeout=10) as client:
        _, before = poses(client)
        done = subprocess.run([sys.executable, str(ROOT / "examples" / script), "--url", url,
                               *extra], capture_output=True, text=True, cwd=ROOT, timeout=180)
        if done.returncode != 0:
            raise RuntimeError(f"bench: {script} failed: {done.stderr[-500:]}")
        time.sleep(0.3)
        _, after = poses(client)
    return math.hypot(after[0] - before[0], after[1] - before[1]) * 1000


def run(quick: bool = False) -> list[Row]:
    """Every motion kind once (quick: one short drive), then the two examples' squares."""
    with DemoProcess(viser=False) as demo:
        url = demo.wait_ready()
        enter_run(url)
        with httpx.Client(base_url=url, timeout=10) as client:
            if quick:
                return motion_rows(client, "drive 0.1 m", {"kind": "drive", "distance": 0.1},
                                   (0.1, 0.0, 0.0))
            rows = motion_rows(client, "drive 1 m", {"kind": "drive", "distance": 1.0},
                               (1.0, 0.0, 0.0))
            rows += motion_rows(client, "drive −0.5 m", {"kind": "drive", "distance": -0.5},
                                (-0.5, 0.0, 0.0))
            rows += motion_rows(client, "turn π/2", {"kind": "turn", "angle": math.pi / 2},
                                (0.0, 0.0, math.pi / 2))
            rows += motion_rows(client, "turn −2π", {"kind": "turn", "angle": -2 * math.pi},
                                (0.0, 0.0, 0.0))
            rows += motion_rows(client, "goto (1, 1, 0)",
                                {"kind": "goto", "x": 1.0, "y": 1.0, "theta": 0.0},
                                (1.0, 1.0, 0.0))
            rows += motion_rows(client, "path, 4 waypoints",
                                {"kind": "path", "waypoints": PATH}, (0.0, 0.0, 0.0),
                                heading=False)
        motions = square_closure(url, "02_motions.py", "--no-path")
        timed = square_closure(url, "01_drive_square.py")
    return [
        *rows,
        Row("0.5 m square by motions (02_motions.py): closure", motions, "mm",
            "true end pose against the true start"),
        Row("0.5 m square by timed velocities (01_drive_square.py): closure", timed, "mm",
            "the same, velocities renewed over HTTP"),
        Row("square closure: timed / motions", timed / max(motions, 1e-3), "ratio",
            "target ≥ 5"),
    ]


if __name__ == "__main__":
    for row in run(quick="--quick" in sys.argv):
        print(f"{row.name}: {row.value:.4g} {row.unit} {row.note}")
