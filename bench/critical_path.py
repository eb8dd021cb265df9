"""The server's own critical path: a /ws/teleop message in → its frame on the wire, with every
output on vs all off, from a scripted client (no browser), so the figure is the server's share.

"On" is the 3D scene server with one scene client (a websocket reading every message, as a
browser's would, minus the drawing), a recording, one Foxglove client subscribed to every
channel, one ROS 2 subscriber of `odometry` and 10 `/ws/odometry` clients, every client
reading in a process of its own. The board is an emulator in a child process
(`p3dx_web.demo.board.ChildBoard`, as the demo runs it), so only the server (and this bench's
teleop client, the same off and on) runs in this process's interpreter. On and off take
turns, so load drift hits both alike; the full run then turns each output on alone, to say
which of them costs the critical path.
"""

from __future__ import annotations

import contextlib
import json
import random
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from .common import Row, percentile
from .foxglove import _with_client
from .latency import Rig, _f32, _velocity_is, rig
from .rig import ROOT, wait_for

POLL_HZ = 50.0
EXCHANGE_MS = 2 * 41 * 10 / 115200 * 1e3
ODOMETRY_CLIENTS = 10


class Drain:
    """The scene and odometry clients, in a process of their own (`bench.ws_drain`)."""

    def __init__(self, specs: list[str]) -> None:
        self.process = subprocess.Popen([sys.executable, "-m", "bench.ws_drain", *specs],
                                        stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                        text=True, cwd=ROOT)
        assert self.process.stdout is not None
        if self.process.stdout.readline().strip() != "ready":
            raise RuntimeError("bench: the websocket clients did not connect")

    def close(self) -> None:
        assert self.process.stdin is not None
        self.process.stdin.close()
        try:
            self.process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        if self.process.stdout is not None:
            self.process.stdout.close()


OUTPUTS = ("scene", "recording", "foxglove", "ros2", "odometry clients")
"""Each output and its client(s); `outputs()` turns on any set of them."""


@contextlib.contextmanager
def outputs(on: bool | frozenset[str]) -> Iterator[Rig]:
    """The rig with these outputs and their clients on (True: all, False: none)."""
    from .ros2 import DOMAIN, Subscriber

    which = frozenset(OUTPUTS) if on is True else frozenset() if on is False else on
    with tempfile.TemporaryDirectory(prefix="p3dx-bench-rec-") as scratch:
        overrides: dict[str, Any] = {}
        if "scene" in which:
            overrides.update(viser=True, viser_port=0)
        if "recording" in which:
            overrides.update(record=True, record_dir=Path(scratch))
        if "foxglove" in which:
            overrides.update(foxglove=True, foxglove_port=0)
        if "ros2" in which:
            overrides.update(ros2=True, ros2_domain_id=DOMAIN)
        subscriber = Subscriber() if "ros2" in which else None
        drain: Drain | None = None
        fox = None
        try:
            with rig(POLL_HZ, board_process=True, **overrides) as r:
                app = r.app
                clients = []
                if "ros2" in which:
                    wait_for(app.state.ros2.ready.is_set, timeout=60, what="ROS 2 node")
                    assert subscriber is not None
                    wait_for(lambda: subscriber.delays(), timeout=60, what="odometry over DDS")
                if "scene" in which:
                    import viser

                    viser_url = app.state.viser_url.replace("http", "ws", 1).rstrip("/")
                    clients.append(f"{viser_url}|viser-v{viser.__version__}")
                if "odometry clients" in which:
                    clients += [r.url.replace("http", "ws", 1) + "/ws/odometry"] * ODOMETRY_CLIENTS
                if clients:
                    drain = Drain(clients)
                if "foxglove" in which:
                    fox = _with_client(r, 3600.0)
                if "recording" in which:
                    assert app.state.recording is not None
                yield r
        finally:
            if drain is not None:
                drain.close()
            if fox is not None:
                fox.kill()
                fox.wait()
                if fox.stdout is not None:
                    fox.stdout.close()
            if subscriber is not None:
                subscriber.close()


def latencies(r: Rig, count: int) -> tuple[list[float], int]:
    """ms from the server's receipt of each teleop message to its frame at the port, and how
    many never reached the port within 2 s (counted, not timed)."""
    rng = random.Random(1)
    found, lost = [], 0
    with r.socket() as socket:
        for k in range(count):
            linear = 0.1 + 0.001 * (k % 100)
            text = json.dumps({"linear": linear, "angular": 0.0})
            mark, sent = r.mark, time.perf_counter()
            socket.send(text)
            try:
                arrived = r.arrival(mark, sent, _velocity_is(_f32(linear)))
            except RuntimeError:
                lost += 1
                continue
            found.append((arrived - r.received.get(text, sent)) * 1e3)
            time.sleep(rng.uniform(0.02, 0.05))  # a teleop page's rate, at a random phase
    return found, lost


def run(quick: bool = False) -> list[Row]:
    """All outputs on ÷ all off: teleop → wire p99 from the server's receipt; then (full run)
    each output alone ÷ off, to say which one costs the critical path."""
    count, rounds = (8, 1) if quick else (150, 2)
    singles = () if quick else OUTPUTS
    configs: list[bool | frozenset[str]] = [False, True, *(frozenset({o}) for o in singles)]
    measured: dict[Any, list[float]] = {c: [] for c in configs}
    lost = dict.fromkeys(configs, 0)
    stalls = dict.fromkeys(configs, 0)
    interval = sys.getswitchinterval()
    for _ in range(rounds):
        for config in configs:
            with outputs(config) as r:
                interval = sys.getswitchinterval()  # the server's, while it runs
                stats = r.app.state.controller.link.stats
                before = stats.stalls
                found, missing = latencies(r, count)
                measured[config] += found
                lost[config] += missing
                stalls[config] += stats.stalls - before
    off99, on99 = (percentile(measured[on], 99) for on in (False, True))
    budget = EXCHANGE_MS + 1.0
    rows = [
        Row("teleop → wire p99 from server receipt, all outputs off", off99, "ms",
            f"n={len(measured[False])}, {lost[False]} never sent within 2 s, link stalls "
            f"{stalls[False]}; poll {POLL_HZ:g} Hz; board in its own process; GIL switch "
            f"interval {interval * 1e3:g} ms"),
        Row("teleop → wire p99 from server receipt, all outputs on", on99, "ms",
            f"n={len(measured[True])}, {lost[True]} never sent within 2 s, link stalls "
            f"{stalls[True]}; scene + 1 scene client, recording, 1 Foxglove client, "
            f"1 ROS 2 subscriber, {ODOMETRY_CLIENTS} /ws/odometry clients"),
        Row("teleop → wire p99, off ÷ on", off99 / on99, "ratio", "target ≥ 0.97"),
        Row("teleop → wire p99 all on ÷ (one exchange + 1 ms)", on99 / budget, "ratio",
            f"{budget:.2f} ms budget; target ≤ 1"),
    ]
    for name in singles:
        alone = frozenset({name})
        p99 = percentile(measured[alone], 99)
        rows.append(Row(f"teleop → wire p99, off ÷ {name} alone", off99 / p99, "ratio",
                        f"{p99:.2f} ms alone, p50 {percentile(measured[alone], 50):.2f}; "
                        f"n={len(measured[alone])}, {lost[alone]} never sent, "
                        f"link stalls {stalls[alone]}"))
    return rows
