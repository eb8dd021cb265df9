"""Drive a square over REST and print the odometry from the WebSocket.

    . .venv/bin/activate         # the environment ./scripts/demo.sh made
    p3dx-web --demo &            # or a server on the real robot
    python examples/01_drive_square.py --side 0.5

Velocity commands hold for the server's command timeout (0.5 s), so they are renewed
every 0.1 s; when this program stops renewing, the server stops the robot by itself.
Each side ends when the odometry says it is long enough, each corner when the heading
has turned 90° (the server ramps accelerations, so timing alone would come up short).
"""

from __future__ import annotations

import argparse
import json
import math
import threading
import time
from collections.abc import Callable

from api_client import Api
from websockets.sync.client import connect

RENEW_PERIOD = 0.1
CHECK_PERIOD = 0.02
TRANSIENT = (503, 504)
"""Link down / no answer: worth another try; anything else (409, 422) is not."""
MAX_TRANSIENT = 5


class DriveApi(Api):
    """The REST client, plus holding a velocity the way a timed program has to."""

    def hold(self, linear: float, angular: float, done: Callable[[], bool]) -> None:
        """Command a velocity until done(), renewing it faster than the timeout."""
        end = time.monotonic() + 30.0
        transient = 0
        renewed = -math.inf
        while not done():
            now = time.monotonic()
            if now > end:
                raise SystemExit("no progress in 30 s: is the robot configured to move?")
            if now - renewed >= RENEW_PERIOD:
                renewed = now
                command = {"linear": linear, "angular": angular}
                status, body = self.call("POST", "/api/velocity", command)
                transient = transient + 1 if status in TRANSIENT else 0
                if status != 200 and (status not in TRANSIENT or transient > MAX_TRANSIENT):
                    raise SystemExit(f"velocity refused ({status}): {body}")
            time.sleep(CHECK_PERIOD)


class Odometry:
    """The latest pose from /ws/odometry (x, y, theta)."""

    def __init__(self) -> None:
        self.pose: tuple[float, float, float] | None = None
        self.arrived = threading.Event()


def print_odometry(ws_url: str, odometry: Odometry, stop: threading.Event) -> None:
    """Keep the latest pose and print it twice a second until stop is set."""
    with connect(ws_url) as socket:
        last = 0.0
        while not stop.is_set():
            try:
                message = json.loads(socket.recv(timeout=0.5))
            except TimeoutError:
                continue
            pose = message["pose"]
            odometry.pose = (pose["x"], pose["y"], pose["theta"])
            odometry.arrived.set()
            if time.monotonic() - last >= 0.5:
                last = time.monotonic()
                pose = message["pose"]
                print(f"odometry seq={message['seq']:6d} x={pose['x']:+.3f} m "
                      f"y={pose['y']:+.3f} m θ={math.degrees(pose['theta']):+7.1f}°", flush=True)


def pose_now(odometry: Odometry) -> tuple[float, float, float]:
    """The latest pose (there is one: main waits for the first)."""
    assert odometry.pose is not None
    return odometry.pose


def angle_left(theta: float, goal: float) -> float:
    """How far (rad, signed, in (-π, π]) the heading still has to turn CCW to reach goal."""
    return math.atan2(math.sin(goal - theta), math.cos(goal - theta))


def main() -> int:
    """Drive the square; return 0 when done."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--url", default="http://127.0.0.1:8000")
    parser.add_argument("--token", default=None)
    parser.add_argument("--side", type=float, default=0.5, help="m")
    parser.add_argument("--speed", type=float, default=0.3, help="m/s")
    parser.add_argument("--turn-rate", type=float, default=1.0, help="rad/s")
    args = parser.parse_args()
    api = DriveApi(args.url, args.token)
    status, body = api.call("POST", "/api/mode", {"mode": "run"})
    if status not in (200, 409):
        raise SystemExit(f"cannot enter Run mode ({status}): {body}")
    _, state = api.call("GET", "/api/state")
    if state["mode"] != "run":
        raise SystemExit(f"the robot is in {state['mode']} mode, not run: {body}")
    ws_url = args.url.replace("http", "ws", 1).rstrip("/") + "/ws/odometry"
    if args.token:
        ws_url += f"?token={args.token}"
    stop = threading.Event()
    odometry = Odometry()
    printer = threading.Thread(target=print_odometry, args=(ws_url, odometry, stop), daemon=True)
    printer.start()
    if not odometry.arrived.wait(5.0):
        raise SystemExit("no odometry from the WebSocket")
    heading0 = pose_now(odometry)[2]
    try:
        for corner in range(4):
            print(f"side {corner + 1}", flush=True)
            x0, y0, _ = pose_now(odometry)
            start, goal = (x0, y0), heading0 + (corner + 1) * math.pi / 2

            def side_done(start: tuple[float, float] = start) -> bool:
                return math.dist(pose_now(odometry)[:2], start) >= args.side

            def corner_done(goal: float = goal) -> bool:
                return angle_left(pose_now(odometry)[2], goal) <= 0.0

            api.hold(args.speed, 0.0, side_done)
            api.hold(0.0, args.turn_rate, corner_done)
    finally:
        api.call("POST", "/api/velocity", {"linear": 0.0, "angular": 0.0})
        stop.set()
        printer.join(timeout=2)
    _, final = api.call("GET", "/api/odometry")
    pose = final["pose"]
    print(f"done: x={pose['x']:+.3f} m y={pose['y']:+.3f} m "
          f"θ={math.degrees(pose['theta']):+.1f}°", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
