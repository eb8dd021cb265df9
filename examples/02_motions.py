"""Drive a square and a path with motions the server runs itself, and print the final errors.

    p3dx-web --demo &            # or a server on the real robot
    python examples/02_motions.py --side 0.5

Each leg is one `POST /api/motion`; the server closes the loop at the poll rate, next to the
wire, on its own pose estimate. This program only waits for each motion to end, following
its state on /ws/odometry (every message carries `motion`), without polling. With --demo
the server also knows the true pose (`/api/state` → `truth`), and the errors against it
are printed too. Compare with 01_drive_square.py, which times velocities over HTTP itself.
"""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

from api_client import Api
from websockets.sync.client import ClientConnection, connect

MOTION_TIMEOUT = 60.0


def run_motion(api: Api, stream: ClientConnection, body: dict[str, Any]) -> dict[str, Any]:
    """Start one motion and wait on the odometry stream until it ends; its final status."""
    status, started = api.call("POST", "/api/motion", body)
    if status != 202:
        raise SystemExit(f"motion {body} refused ({status}): {started}")
    while True:
        message = json.loads(stream.recv(timeout=MOTION_TIMEOUT))
        motion = message.get("motion") or {}
        if motion.get("id") == started["id"] and motion.get("state") != "running":
            break
    _, final = api.call("GET", "/api/motion")
    if final["state"] != "done":
        raise SystemExit(f"motion {body} {final['state']}: {final['reason']}")
    return dict(final)


def poses(api: Api) -> tuple[tuple[float, float, float], tuple[float, float, float] | None]:
    """The server's pose estimate, and the true pose when the server runs the demo."""
    _, state = api.call("GET", "/api/state")
    pose = state["odometry"]["pose"]
    truth = state.get("truth")
    return ((pose["x"], pose["y"], pose["theta"]),
            (truth["x"], truth["y"], truth["theta"]) if truth else None)


def error(goal: tuple[float, float, float], pose: tuple[float, float, float]) -> str:
    """Position and heading error of pose against goal, printed."""
    distance = math.hypot(pose[0] - goal[0], pose[1] - goal[1])
    heading = math.degrees(math.remainder(pose[2] - goal[2], math.tau))
    return f"{distance * 100:5.2f} cm, {heading:+6.2f}°"


def report(name: str, goal: tuple[float, float, float], api: Api,
           truth_goal: tuple[float, float, float] | None) -> None:
    """Print the final errors by the estimate and, in the demo, against the truth."""
    estimate, truth = poses(api)
    line = f"{name}: error by the estimate {error(goal, estimate)}"
    if truth is not None and truth_goal is not None:
        line += f"; against the ground truth {error(truth_goal, truth)}"
    print(line, flush=True)


def offset(origin: tuple[float, float, float], ahead: float, left: float) -> list[float]:
    """The odom-frame point ahead/left of origin (m)."""
    c, s = math.cos(origin[2]), math.sin(origin[2])
    return [origin[0] + c * ahead - s * left, origin[1] + s * ahead + c * left]


def main() -> int:
    """Drive the square, then the path; return 0 when both are done."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--url", default="http://127.0.0.1:8000")
    parser.add_argument("--token", default=None)
    parser.add_argument("--side", type=float, default=0.5, help="m")
    parser.add_argument("--speed", type=float, default=None, help="m/s (default: server's)")
    parser.add_argument("--no-path", action="store_true", help="drive the square only")
    args = parser.parse_args()
    api = Api(args.url, args.token)
    status, body = api.call("POST", "/api/mode", {"mode": "run"})
    if status not in (200, 409):
        raise SystemExit(f"cannot enter Run mode ({status}): {body}")
    ws_url = args.url.replace("http", "ws", 1).rstrip("/") + "/ws/odometry"
    if args.token:
        ws_url += f"?token={args.token}"
    limits = {"max_linear": args.speed} if args.speed else {}
    with connect(ws_url) as stream:
        start, truth_start = poses(api)
        for corner in range(4):
            leg = run_motion(api, stream, {"kind": "drive", "distance": args.side, **limits})
            turn = run_motion(api, stream, {"kind": "turn", "angle": math.pi / 2})
            print(f"side {corner + 1}: drive {leg['elapsed']:.2f} s "
                  f"(ideal {leg['ideal_time']:.2f} s), turn {turn['elapsed']:.2f} s "
                  f"(ideal {turn['ideal_time']:.2f} s)", flush=True)
        report("square closed", start, api, truth_start)
        if args.no_path:
            return 0
        start, truth_start = poses(api)
        side = args.side
        waypoints = [offset(start, a * side, b * side)
                     for a, b in ((1.0, 0.0), (1.5, 0.5), (1.0, 1.0), (0.0, 1.0), (0.0, 0.0))]
        path = run_motion(api, stream, {"kind": "path", "waypoints": waypoints, **limits})
        closest = ", ".join(f"{c * 100:.1f}" for c in path["closest"])
        print(f"path: {path['elapsed']:.2f} s; closest to each waypoint (cm): {closest}")
        goal = (waypoints[-1][0], waypoints[-1][1], start[2])
        estimate, truth = poses(api)
        end = math.hypot(estimate[0] - goal[0], estimate[1] - goal[1])
        line = f"path end: error by the estimate {end * 100:5.2f} cm"
        if truth is not None and truth_start is not None:
            true_end = math.hypot(truth[0] - truth_start[0], truth[1] - truth_start[1])
            line += f"; against the ground truth {true_end * 100:5.2f} cm"
        print(line, flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
