"""ROS 2 on vs off: the link's paced exchanges/s, teleop → wire, status answer → `odometry`.

Three ways, each with the same rig (real app under uvicorn in a thread, the emulator behind
a pty at 115200 baud, polling at the top rate so the line is saturated) and, when ROS 2 is
on, one plain rclpy subscriber in a process of its own:

- `off`: no ROS 2 at all (the baseline);
- `node process`: `--ros2` as shipped, the node in a child process fed over a pipe;
- `in-process`: the alternative not shipped, an rclpy node in the server's own process (a
  bus listener publishing on the loop thread, its executor spinning on a thread), measured
  so the choice rests on numbers.

The rigs take turns (off, node, in-process, and again), so load drift hits all alike.
"""

from __future__ import annotations

import contextlib
import json
import os
import statistics
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from p3dx_web.core import events
from p3dx_web.ros2.environment import node_environment

from .common import Row, percentile
from .latency import Rig, command_latencies, rig
from .rig import ROOT, wait_for

POLL_HZ = 140.0
"""The top poll rate: the link is busy all the time, so any slowdown shows."""
MODES = ("off", "node process", "in-process")
SUBSCRIBER = Path(__file__).with_name("ros2_subscriber.py")
DOMAIN = 1 + os.getpid() % 100


class Subscriber:
    """bench/ros2_subscriber.py as a child process on DOMAIN."""

    def __init__(self) -> None:
        self.process = subprocess.Popen(
            [sys.executable, str(SUBSCRIBER)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
            text=True, env=node_environment(os.environ, DOMAIN))
        assert self._ask(None) == "ready"

    def _ask(self, line: str | None) -> str:
        assert self.process.stdin is not None and self.process.stdout is not None
        if line is not None:
            self.process.stdin.write(line + "\n")
            self.process.stdin.flush()
        return self.process.stdout.readline().strip()

    def delays(self) -> list[float]:
        """ms from status answer to arrival, for every message since the last reset."""
        found: list[float] = json.loads(self._ask("stats"))["delays_ms"]
        return found

    def reset(self) -> None:
        """Forget what came so far."""
        self._ask("reset")

    def close(self) -> None:
        """Close its stdin; kill it if it lingers."""
        assert self.process.stdin is not None
        self.process.stdin.close()
        try:
            self.process.wait(10)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        if self.process.stdout is not None:
            self.process.stdout.close()


class InProcessNode:
    """The alternative: rclpy in the server's process, publishing on the loop thread."""

    accepts = (events.Odometry,)

    def __init__(self) -> None:
        import rclpy
        from nav_msgs.msg import Odometry
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        self._rclpy, self._message = rclpy, Odometry
        self._context = rclpy.Context()
        rclpy.init(context=self._context, domain_id=DOMAIN,
                   signal_handler_options=SignalHandlerOptions.NO)
        self._node = rclpy.create_node("p3dx", context=self._context)
        self._publisher = self._node.create_publisher(Odometry, "odometry", 10)
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self._node)
        self._spinner = threading.Thread(target=self._spin, name="bench-rclpy", daemon=True)
        self._spinner.start()

    def _spin(self) -> None:
        with contextlib.suppress(Exception):
            self._executor.spin()

    def on_event(self, event: events.Event) -> None:
        """Convert and publish, as a naive in-process bridge would."""
        assert isinstance(event, events.Odometry)
        m, msg = event.message, self._message()
        msg.header.stamp.sec = int(m["stamp"])
        msg.header.stamp.nanosec = int((m["stamp"] % 1.0) * 1e9)
        msg.header.frame_id, msg.child_frame_id = "odom", "base_link"
        msg.pose.pose.position.x, msg.pose.pose.position.y = m["pose"]["x"], m["pose"]["y"]
        q = m["pose"]["orientation"]
        msg.pose.pose.orientation.z, msg.pose.pose.orientation.w = q["z"], q["w"]
        msg.twist.twist.linear.x = m["twist"]["linear"]
        msg.twist.twist.angular.z = m["twist"]["angular"]
        self._publisher.publish(msg)

    def stop(self) -> None:
        """Tear the node down."""
        self._executor.shutdown()
        self._spinner.join(timeout=5)
        self._node.destroy_node()
        self._rclpy.shutdown(context=self._context)


@contextmanager
def ros_rig(mode: str) -> Iterator[Rig]:
    """The latency bench's rig at POLL_HZ with ROS 2 as mode says."""
    with rig(POLL_HZ, ros2=mode == "node process", ros2_domain_id=DOMAIN,
             transaction_timeout=0.1) as r:  # the emulator shares this process's GIL
        app = r.app
        if mode == "node process":
            wait_for(app.state.ros2.ready.is_set, timeout=60, what="ROS 2 node")
        inproc = InProcessNode() if mode == "in-process" else None
        if inproc is not None:
            app.state.controller.bus.add_listener(inproc)
        try:
            yield r
        finally:
            if inproc is not None:
                app.state.controller.bus.remove_listener(inproc)


def exchanges_per_second(r: Rig, seconds: float) -> float:
    """Answered-or-not exchanges the link made per second over seconds."""
    stats = r.app.state.controller.link.stats
    tx0, t0 = stats.tx_frames, time.perf_counter()
    time.sleep(seconds)
    return (stats.tx_frames - tx0) / (time.perf_counter() - t0)


def measure(mode: str, seconds: float, count: int) -> dict[str, Any]:
    """One rig: exchanges/s, teleop → wire from server receipt, odometry delays."""
    subscriber = Subscriber() if mode != "off" else None
    try:
        with ros_rig(mode) as r:
            if subscriber is not None:
                wait_for(lambda: subscriber.delays(), timeout=60, what="odometry over DDS")
                subscriber.reset()
            polled = r.app.state.controller.link.stats.tx_frames
            rate = exchanges_per_second(r, seconds)
            _, from_server = command_latencies(r, count)
            delays = subscriber.delays() if subscriber is not None else []
            polled = r.app.state.controller.link.stats.tx_frames - polled
        return {"rate": rate, "teleop": from_server, "delays": delays, "exchanges": polled}
    finally:
        if subscriber is not None:
            subscriber.close()


def measure_isolated(mode: str, seconds: float, count: int) -> dict[str, Any]:
    """measure() in a child process: rclpy in-process leaves fds and native threads behind."""
    result = subprocess.run(
        [sys.executable, "-m", "bench.ros2", mode, str(seconds), str(count)],
        capture_output=True, text=True, timeout=600, cwd=ROOT, check=False)
    if result.returncode != 0:
        raise RuntimeError(f"bench: ros2 {mode} failed: {result.stderr[-2000:]}")
    found: dict[str, Any] = json.loads(result.stdout.strip().splitlines()[-1])
    return found


def _paired(found: dict[str, list[dict[str, Any]]], mode: str, figure: str) -> str:
    """Each round's ratio against the off rig of the same round (higher is better for ROS 2)."""
    def value(x: dict[str, Any]) -> float:
        return x["rate"] if figure == "rate" else percentile(x["teleop"], 99)
    ratios = [value(on) / value(off) if figure == "rate" else value(off) / value(on)
              for on, off in zip(found[mode], found["off"], strict=True)]
    return ", ".join(f"{r:.3f}" for r in ratios)


def run(quick: bool = False) -> list[Row]:
    """The issue's bench: ROS 2 on (one subscriber) vs off."""
    seconds, count, rounds = (1.0, 8, 1) if quick else (6.0, 100, 3)
    found: dict[str, list[dict[str, Any]]] = {mode: [] for mode in MODES}
    for _ in range(rounds):
        for mode in MODES:
            run_one = measure_isolated if mode == "in-process" else measure
            for attempt in range(3):  # a loaded machine can lose the link for a moment
                try:
                    found[mode].append(run_one(mode, seconds, count))
                    break
                except RuntimeError as exc:
                    if attempt == 2:
                        raise
                    print(f"bench: ros2 {mode}: {exc}; again", file=sys.stderr)
    rate = {m: statistics.mean(x["rate"] for x in found[m]) for m in MODES}
    teleop = {m: [v * 1e3 for x in found[m] for v in x["teleop"]] for m in MODES}
    p99 = {m: percentile(teleop[m], 99) for m in MODES}
    rows = [Row(f"{m}: paced exchanges/s (poll {POLL_HZ:g} Hz)", rate[m], "exchanges/s",
                "baseline" if m == "off" else "one subscriber") for m in MODES]
    for m in MODES[1:]:
        shipped = "as shipped" if m == "node process" else "not shipped"
        rows.append(Row(f"{m} / off: paced exchanges/s", rate[m] / rate["off"], "ratio",
                        f"{shipped}; per round {_paired(found, m, 'rate')}; target ≥ 0.97"))
    rates = [x["rate"] for x in found["off"]]
    rows.append(Row("off vs off: paced exchanges/s, lowest / highest round",
                    min(rates) / max(rates), "ratio", "the noise floor"))
    rows += [Row(f"{m}: teleop → wire p99, from server receipt", p99[m], "ms",
                 f"p50 {percentile(teleop[m], 50):.2f}, n={len(teleop[m])}") for m in MODES]
    for m in MODES[1:]:
        rows.append(Row(f"off / {m}: teleop → wire p99", p99["off"] / p99[m], "ratio",
                        f"per round {_paired(found, m, 'p99')}; target ≥ 0.97"))
    per_round = [percentile([v * 1e3 for v in x["teleop"]], 99) for x in found["off"]]
    rows.append(Row("off vs off: teleop → wire p99, lowest / highest round", min(per_round)
                    / max(per_round), "ratio", "the noise floor: "
                    + ", ".join(f"{v:.2f}" for v in per_round) + " ms"))
    for m in MODES[1:]:
        delays = [d for x in found[m] for d in x["delays"]]
        sent = sum(x["exchanges"] for x in found[m])
        rows.append(Row(f"{m}: status answer → odometry received p50", percentile(delays, 50),
                        "ms", "at the subscriber, same clock"))
        rows.append(Row(f"{m}: status answer → odometry received p99", percentile(delays, 99),
                        "ms", f"max {max(delays, default=float('nan')):.2f}, n={len(delays)} "
                        f"of ~{sent} exchanges"))
    return rows


if __name__ == "__main__":  # one measure() for measure_isolated: mode seconds count
    print(json.dumps(measure(sys.argv[1], float(sys.argv[2]), int(sys.argv[3]))))
