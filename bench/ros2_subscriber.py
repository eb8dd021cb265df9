"""One plain rclpy subscriber of `odometry` for `bench/ros2.py`, in a process of its own.

Each message's delay is its arrival (wall clock) minus its header stamp (the wall-clock time
the status answer arrived at the server): same machine, same clock. Lines on stdin:
`reset` clears, `stats` answers {"n", "delays_ms"} on stdout; EOF ends it.
"""

from __future__ import annotations

import json
import sys
import threading
import time

import rclpy
from nav_msgs.msg import Odometry
from rclpy.executors import SingleThreadedExecutor


def main() -> None:
    """Subscribe until stdin closes."""
    rclpy.init()
    node = rclpy.create_node("p3dx_bench_subscriber")
    lock = threading.Lock()
    delays: list[float] = []

    def on_odometry(msg: Odometry) -> None:
        delay = time.time() - (msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)
        with lock:
            delays.append(delay * 1e3)

    node.create_subscription(Odometry, "odometry", on_odometry, 50)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    print("ready", flush=True)
    for line in sys.stdin:
        with lock:
            if line.strip() == "reset":
                delays.clear()
                print("{}", flush=True)
            else:
                print(json.dumps({"n": len(delays), "delays_ms": delays}), flush=True)
    executor.shutdown()
    spinner.join(timeout=5)
    node.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    main()
