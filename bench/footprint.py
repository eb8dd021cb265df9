"""Footprint of `p3dx-web --demo`: time to the first `/api/health` 200, memory after driving.

Baselines in the same run: a bare interpreter (`python -c pass`) and the simplest server
doing the same first job, a FastAPI app with one `/api/health` route under uvicorn. Both
are child processes polled from here every 10 ms from the moment they are spawned.
"""

from __future__ import annotations

import json
import math
import statistics
import subprocess
import sys
import time

import httpx
from websockets.sync.client import connect

from .common import Row
from .rig import ROOT, ChildProcess, DemoProcess, enter_run, free_port, wait_for

BARE_SERVER = """
import sys, uvicorn
from fastapi import FastAPI
app = FastAPI()
@app.get("/api/health")
async def health():
    return {"status": "ok"}
uvicorn.run(app, host="127.0.0.1", port=int(sys.argv[1]), log_level="warning")
"""


def _until_healthy(port: int, started: float, timeout: float = 90.0) -> float:
    """Seconds from started to the first 200 from /api/health on port."""
    url = f"http://127.0.0.1:{port}/api/health"
    deadline = time.perf_counter() + timeout
    with httpx.Client(timeout=1.0) as client:
        while time.perf_counter() < deadline:
            try:
                if client.get(url).status_code == 200:
                    return time.perf_counter() - started
            except httpx.TransportError:
                pass
            time.sleep(0.01)
    raise RuntimeError(f"bench: no /api/health 200 on port {port}")


def bare_python_seconds() -> float:
    """Wall time of `python -c pass`."""
    start = time.perf_counter()
    subprocess.run([sys.executable, "-c", "pass"], check=True, cwd=ROOT)
    return time.perf_counter() - start


def drive(base: str, seconds: float) -> int:
    """Drive figure-eights over /ws/teleop at 20 Hz for seconds; commands sent."""
    enter_run(base)
    sent = 0
    with connect(base.replace("http", "ws", 1) + "/ws/teleop", open_timeout=10,
                 max_queue=None) as socket:
        start = time.perf_counter()
        while (elapsed := time.perf_counter() - start) < seconds:
            socket.send(json.dumps({"linear": 0.3, "angular": round(math.sin(elapsed), 3)}))
            sent += 1
            time.sleep(0.05)
    return sent


def _drive_and_measure(demo: DemoProcess, port: int, seconds: float
                       ) -> tuple[int, dict[str, int], int, float]:
    """(idle RSS KiB, memory after driving, commands sent, CPU s so far) of a healthy demo."""
    base = f"http://127.0.0.1:{port}"
    wait_for(lambda: httpx.get(base + "/api/state", timeout=5).json()["mode"] == "config",
             timeout=30, what="demo link up")
    idle_kib = demo.memory_kib()["VmRSS"]
    commands = drive(base, seconds)
    return idle_kib, demo.memory_kib(), commands, demo.cpu_seconds()


def run(quick: bool = False) -> list[Row]:
    """Item 6 of the issue; quick=True drives for one second without the 3D scene."""
    drive_seconds, rounds = (1.0, 1) if quick else (60.0, 3)
    if not quick:  # warm the page cache for both servers alike
        subprocess.run([sys.executable, "-c", "import p3dx_web.app, viser"], check=True, cwd=ROOT)
    python_s = bare_python_seconds()
    bare_times, demo_times = [], []
    for index in range(rounds):
        port = free_port()
        with ChildProcess(["-c", BARE_SERVER, str(port)]) as bare:
            bare_times.append(_until_healthy(port, bare.started))
            bare_kib = bare.memory_kib()["VmRSS"]
        port = free_port()
        with DemoProcess(viser=not quick, port=port) as demo:
            demo_times.append(_until_healthy(port, demo.started))
            if index < rounds - 1:
                continue
            idle_kib, memory, commands, cpu = _drive_and_measure(demo, port, drive_seconds)
    bare_s, demo_s = statistics.median(bare_times), statistics.median(demo_times)
    scene = "with" if not quick else "without"
    return [
        Row("bare `python -c pass`", python_s, "s", "baseline"),
        Row("bare FastAPI+uvicorn: spawn → first /api/health 200", bare_s, "s",
            f"baseline; median of {rounds}"),
        Row(f"p3dx-web --demo ({scene} viser): spawn → first /api/health 200", demo_s, "s",
            f"median of {rounds}"),
        Row("demo start / bare FastAPI start", demo_s / bare_s, "ratio"),
        Row("bare FastAPI+uvicorn resident memory", bare_kib / 1024, "MiB", "baseline"),
        Row("demo resident memory, link up, idle", idle_kib / 1024, "MiB"),
        Row(f"demo resident memory after {drive_seconds:g} s of driving", memory["VmRSS"] / 1024,
            "MiB", f"peak {memory['VmHWM'] / 1024:.1f} MiB; {commands} teleop commands"),
        Row("demo memory / bare FastAPI", memory["VmRSS"] / bare_kib, "ratio"),
        Row("demo memory growth while driving", (memory["VmRSS"] - idle_kib) / 1024, "MiB"),
        Row("demo CPU from spawn to the end of driving", cpu, "s"),
    ]
