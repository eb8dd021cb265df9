"""Drive a square over REST and print the odometry from the WebSocket.

    p3dx-web --demo &            # or a server on the real robot
    python examples/01_drive_square.py --side 0.5

Velocity commands hold for the server's command timeout (0.5 s), so they are renewed
every 0.1 s; when this program stops renewing, the server stops the robot by itself.
"""

from __future__ import annotations

import argparse
import json
import math
import threading
import time
import urllib.error
import urllib.request
from typing import Any

from websockets.sync.client import connect

RENEW_PERIOD = 0.1


class Api:
    """A tiny JSON client for the p3dx-web REST API (standard library only)."""

    def __init__(self, url: str, token: str | None) -> None:
        self.url = url.rstrip("/")
        self.token = token

    def call(self, method: str, path: str, body: dict[str, Any] | None = None) -> Any:
        """Send one request; return (status, decoded JSON)."""
        headers = {"content-type": "application/json"}
        if self.token:
            headers["authorization"] = f"Bearer {self.token}"
        data = json.dumps(body).encode() if body is not None else None
        request = urllib.request.Request(self.url + path, data, headers, method=method)
        try:
            with urllib.request.urlopen(request, timeout=5) as response:
                return response.status, json.load(response)
        except urllib.error.HTTPError as exc:
            return exc.code, json.load(exc)

    def hold(self, linear: float, angular: float, seconds: float) -> None:
        """Command a velocity for seconds, renewing it faster than the timeout."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            command = {"linear": linear, "angular": angular}
            status, body = self.call("POST", "/api/velocity", command)
            if status != 200:
                raise SystemExit(f"velocity refused ({status}): {body}")
            time.sleep(RENEW_PERIOD)


def print_odometry(ws_url: str, stop: threading.Event) -> None:
    """Print the pose from /ws/odometry twice a second until stop is set."""
    with connect(ws_url) as socket:
        last = 0.0
        while not stop.is_set():
            try:
                message = json.loads(socket.recv(timeout=0.5))
            except TimeoutError:
                continue
            if time.monotonic() - last >= 0.5:
                last = time.monotonic()
                pose = message["pose"]
                print(f"odometry seq={message['seq']:6d} x={pose['x']:+.3f} m "
                      f"y={pose['y']:+.3f} m θ={math.degrees(pose['theta']):+7.1f}°", flush=True)


def main() -> int:
    """Drive the square; return 0 when done."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--url", default="http://127.0.0.1:8000")
    parser.add_argument("--token", default=None)
    parser.add_argument("--side", type=float, default=0.5, help="m")
    parser.add_argument("--speed", type=float, default=0.3, help="m/s")
    parser.add_argument("--turn-rate", type=float, default=1.0, help="rad/s")
    args = parser.parse_args()
    api = Api(args.url, args.token)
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
    printer = threading.Thread(target=print_odometry, args=(ws_url, stop), daemon=True)
    printer.start()
    try:
        for corner in range(4):
            print(f"side {corner + 1}", flush=True)
            api.hold(args.speed, 0.0, args.side / args.speed)
            api.hold(0.0, args.turn_rate, (math.pi / 2) / args.turn_rate)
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
