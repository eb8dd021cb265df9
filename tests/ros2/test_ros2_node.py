"""The node's conversion with a heading and a covariance the emulated board cannot give.

The node process is fed one odometry line as the server would write it (θ = 1 rad, a
covariance of 36 distinct numbers); the plain rclpy probe must receive them as sent.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import threading
import time
from collections.abc import Iterator

import pytest

from p3dx_web.ros2.environment import node_environment
from protocol import yaw_quaternion
from tests.ros2.conftest import RosProbe, free_domain


@pytest.fixture(scope="module")
def node_and_probe() -> Iterator[tuple[subprocess.Popen[bytes], RosProbe]]:
    """The node process alone (no server) and a probe, on a domain of their own."""
    domain = free_domain()
    node = subprocess.Popen([sys.executable, "-m", "p3dx_web.ros2.node"],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            env=node_environment(os.environ, domain))
    assert node.stdin is not None and node.stdout is not None
    node.stdin.write(b'{"t": "hello", "config": {}}\n')
    node.stdin.flush()
    assert json.loads(node.stdout.readline())["t"] == "ready"
    probe = RosProbe(domain)
    yield node, probe
    probe.close()
    node.stdin.close()
    assert node.wait(10) == 0


def test_heading_and_covariance_reach_ros2_as_the_server_sent_them(
    node_and_probe: tuple[subprocess.Popen[bytes], RosProbe],
) -> None:
    node, probe = node_and_probe
    assert node.stdin is not None
    theta = 1.0
    qx, qy, qz, qw = yaw_quaternion(theta)
    pose_cov = [0.001 * (i + 1) for i in range(36)]
    twist_cov = [0.002 * (i + 1) for i in range(36)]

    def feed() -> None:  # until the probe has matched the node's publisher, messages are lost
        message = {"stamp": time.time(), "seq": 1, "frame_id": "odom",
                   "child_frame_id": "base_link",
                   "pose": {"x": 1.5, "y": -0.5, "theta": theta,
                            "orientation": {"x": qx, "y": qy, "z": qz, "w": qw},
                            "covariance": pose_cov},
                   "twist": {"linear": 0.2, "angular": 0.3, "covariance": twist_cov}}
        node.stdin.write((json.dumps({"t": "odom", "m": message}) + "\n").encode())
        node.stdin.flush()

    stop = threading.Event()

    def keep_feeding() -> None:
        while not stop.is_set():
            feed()
            stop.wait(0.05)

    feeder = threading.Thread(target=keep_feeding, daemon=True)
    feeder.start()
    try:
        got = probe.ask("odometry", n=3)["messages"]
    finally:
        stop.set()
        feeder.join(5)
    assert len(got) >= 3
    ros = got[-1]
    assert ros["q"] == pytest.approx([0.0, 0.0, math.sin(theta / 2), math.cos(theta / 2)])
    assert (ros["x"], ros["y"], ros["linear"]) == pytest.approx((1.5, -0.5, 0.2))
    assert ros["pose_covariance"] == pytest.approx(pose_cov)
    assert ros["twist_covariance"] == pytest.approx(twist_cov)
    assert (ros["frame_id"], ros["child_frame_id"]) == ("odom", "base_link")
