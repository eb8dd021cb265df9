"""Foxglove live on (one client subscribed to every channel, in its own process) vs off.

Each round runs both, in turns, so load drift hits both alike: the paced link's exchanges/s
at the fastest poll (115200 baud), teleop → wire p99 at the default 50 Hz poll, and this
process's CPU (server, emulator and the bench) per second of it.
"""

from __future__ import annotations

import subprocess
import sys
import time
from typing import Any

from .common import Row, percentile
from .latency import command_latencies, rig

FAST_POLL_HZ = 140.0


def _with_client(r: Any, seconds: float) -> subprocess.Popen[str] | None:
    url = r.app.state.foxglove_url
    if url is None:
        return None
    child = subprocess.Popen([sys.executable, "-m", "bench.fox_subscriber", url, str(seconds)],
                             stdout=subprocess.PIPE, text=True)
    assert child.stdout is not None
    if child.stdout.readline().strip() != "subscribed":
        raise RuntimeError("bench: the Foxglove client did not subscribe")
    return child


def _finish(child: subprocess.Popen[str] | None) -> int:
    if child is None:
        return 0
    out, _ = child.communicate(timeout=60)
    return int(out.split()[-1])


def measure(on: bool, seconds: float, count: int) -> dict[str, float]:
    """One run: exchange rate and CPU at the fastest poll, then teleop latency at 50 Hz."""
    overrides: dict[str, Any] = {"foxglove": True, "foxglove_port": 0} if on else {}
    with rig(FAST_POLL_HZ, **overrides) as r:
        child = _with_client(r, seconds + 1.0)
        link = r.app.state.controller.link
        tx0, cpu0, t0 = link.stats.tx_frames, time.process_time(), time.perf_counter()
        time.sleep(seconds)
        elapsed = time.perf_counter() - t0
        rate = (link.stats.tx_frames - tx0) / elapsed
        cpu = (time.process_time() - cpu0) / elapsed
        messages = _finish(child)
    with rig(50.0, **overrides) as r:
        child = _with_client(r, 60.0)
        _client, from_server = command_latencies(r, count)
        if child is not None:
            child.kill()
            child.wait()
    return {"rate": rate, "cpu": cpu, "p99": percentile([v * 1e3 for v in from_server], 99),
            "messages": messages / (seconds + 1.0)}


def run(quick: bool = False) -> list[Row]:
    """Foxglove on ÷ off; quick=True is a short smoke."""
    seconds, count, rounds = (1.0, 8, 1) if quick else (8.0, 120, 2)
    runs: dict[bool, list[dict[str, float]]] = {False: [], True: []}
    for _ in range(rounds):
        for on in (False, True):
            runs[on].append(measure(on, seconds, count))

    def mean(on: bool, key: str) -> float:
        return sum(m[key] for m in runs[on]) / len(runs[on])

    rate_ratio = mean(True, "rate") / mean(False, "rate")
    p99_ratio = mean(False, "p99") / mean(True, "p99")
    return [
        Row("paced link exchanges/s, Foxglove on (1 client) / off", rate_ratio, "ratio",
            f"target ≥ 0.97; {mean(True, 'rate'):.1f} vs {mean(False, 'rate'):.1f}/s at "
            f"poll {FAST_POLL_HZ:g} Hz"),
        Row("teleop → wire p99, Foxglove off / on", p99_ratio, "ratio",
            f"target ≥ 0.97; on {mean(True, 'p99'):.2f} ms, off {mean(False, 'p99'):.2f} ms "
            "(poll 50 Hz)"),
        Row("process CPU with one Foxglove client, on − off",
            mean(True, "cpu") - mean(False, "cpu"), "cores",
            f"on {mean(True, 'cpu'):.3f}, off {mean(False, 'cpu'):.3f} (server, "
            f"emulator and bench; the client is its own process); poll {FAST_POLL_HZ:g} Hz"),
        Row("Foxglove messages received per second by the client", mean(True, "messages"),
            "msg/s", "every channel subscribed"),
    ]
