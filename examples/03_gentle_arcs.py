"""Drive gentle arcs on the demo and print how far each pose estimate drifts from the truth.

    p3dx-web --demo &
    python examples/03_gentle_arcs.py --seconds 40

Alternating arcs at 0.25 m/s and ±0.25 rad/s, renewed every 0.1 s. Every half second it
reads `/api/state`, whose `drift` (demo only) compares the server's estimate and the
board's own with the emulator's physical robot; at the end it prints the largest of each.
"""

from __future__ import annotations

import argparse
import json
import math
import time
import urllib.error
import urllib.request
from typing import Any


def call(url: str, method: str, path: str, body: dict[str, Any] | None = None,
         token: str | None = None) -> Any:
    """One JSON request; the decoded answer (HTTP errors raise)."""
    headers = {"content-type": "application/json"}
    if token:
        headers["authorization"] = f"Bearer {token}"
    data = json.dumps(body).encode() if body is not None else None
    request = urllib.request.Request(url + path, data, headers, method=method)
    with urllib.request.urlopen(request, timeout=5) as response:
        return json.load(response)


def main() -> None:
    """Entry point."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--url", default="http://127.0.0.1:8000")
    parser.add_argument("--token")
    parser.add_argument("--seconds", type=float, default=40.0)
    parser.add_argument("--arc", type=float, default=10.0, help="s per arc before turning back")
    args = parser.parse_args()
    url = args.url.rstrip("/")
    if call(url, "GET", "/api/state", token=args.token)["mode"] != "run":
        call(url, "POST", "/api/mode", {"mode": "run"}, args.token)
    call(url, "POST", "/api/odometry/reset", {}, args.token)
    worst = {"host": (0.0, 0.0), "firmware": (0.0, 0.0)}
    start = last_sample = time.monotonic()
    while (now := time.monotonic()) - start < args.seconds:
        side = 1.0 if int((now - start) // args.arc) % 2 == 0 else -1.0
        try:
            call(url, "POST", "/api/velocity", {"linear": 0.25, "angular": 0.25 * side},
                 args.token)
        except urllib.error.HTTPError as exc:
            if exc.code not in (503, 504):  # link down / one lost answer: try again
                raise
        if now - last_sample >= 0.5:
            last_sample = now
            drift = call(url, "GET", "/api/state", token=args.token).get("drift")
            if drift is None:
                raise SystemExit("no drift in /api/state: is this p3dx-web --demo?")
            for who, d in drift.items():
                worst[who] = (max(worst[who][0], d["position"]),
                              max(worst[who][1], abs(d["heading"])))
            print(f"t={now - start:5.1f} s  server {drift['host']['position']:.3f} m "
                  f"{math.degrees(drift['host']['heading']):+6.2f}°   board "
                  f"{drift['firmware']['position']:.3f} m "
                  f"{math.degrees(drift['firmware']['heading']):+7.2f}°", flush=True)
        time.sleep(0.1)
    call(url, "POST", "/api/velocity", {"linear": 0.0, "angular": 0.0}, args.token)
    for who, name in (("host", "server"), ("firmware", "board")):
        position, heading = worst[who]
        print(f"largest drift, {name}: {position:.3f} m, {math.degrees(heading):.2f}°")


if __name__ == "__main__":
    main()
