"""A plain rclpy node for the tests, run in a process of its own (none of the bridge's code).

Driven over stdin/stdout, one JSON object a line, so one DDS discovery serves a whole test:
`odometry` (collect n messages), `drive` / `halt` (publish Twist at a rate, or stop
publishing), `call` (a std_srvs/SetBool service), `param` (set one parameter of /p3dx),
`diagnostics` (wait for one DiagnosticArray). Each request gets one answer line.
"""

from __future__ import annotations

import json
import sys
import threading
import time
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from std_srvs.srv import SetBool

WAIT = 60.0
"""s: DDS discovery on a loaded machine can be slow; waits are wide."""


class Probe(Node):
    """Subscribes to what p3dx publishes, publishes what it takes."""

    def __init__(self) -> None:
        super().__init__("p3dx_test_probe")
        self.lock = threading.Lock()
        self.odometry: list[tuple[float, Odometry]] = []
        self.diagnostics: list[DiagnosticArray] = []
        self.create_subscription(Odometry, "odometry", self._on_odometry, 50)
        self.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, 10)
        self.twist = self.create_publisher(Twist, "p3dx_command_velocity", 10)
        self.driving: threading.Event | None = None

    def _on_odometry(self, msg: Odometry) -> None:
        with self.lock:
            self.odometry.append((time.time(), msg))

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        with self.lock:
            self.diagnostics.append(msg)

    def drive(self, linear: float, angular: float, hz: float) -> None:
        """Publish Twist at hz on a thread until `halt`."""
        self.halt()
        stop = self.driving = threading.Event()

        def run() -> None:
            while not stop.is_set():
                msg = Twist()
                msg.linear.x, msg.angular.z = linear, angular
                self.twist.publish(msg)
                stop.wait(1.0 / hz)

        threading.Thread(target=run, daemon=True).start()

    def halt(self) -> None:
        """Stop publishing (nothing more is sent, not even a zero)."""
        if self.driving is not None:
            self.driving.set()
            self.driving = None


def _wait_future(future: Any) -> Any:
    deadline = time.monotonic() + WAIT
    while not future.done() and time.monotonic() < deadline:
        time.sleep(0.01)
    return future.result() if future.done() else None


def handle(probe: Probe, request: dict[str, Any]) -> dict[str, Any]:
    """Carry out one request."""
    op = request["op"]
    if op == "odometry":
        with probe.lock:
            probe.odometry.clear()
        deadline = time.monotonic() + request.get("timeout", WAIT)
        while time.monotonic() < deadline:
            with probe.lock:
                if len(probe.odometry) >= request["n"]:
                    break
            time.sleep(0.01)
        with probe.lock:
            got = list(probe.odometry)
        return {"messages": [_odometry(received, msg) for received, msg in got]}
    if op == "drive":
        probe.drive(request["linear"], request["angular"], request.get("hz", 20.0))
        return {"ok": True}
    if op == "halt":
        probe.halt()
        return {"ok": True}
    if op == "call":
        client = probe.create_client(SetBool, request["service"])
        if not client.wait_for_service(timeout_sec=WAIT):
            return {"error": "service not found"}
        result = _wait_future(client.call_async(SetBool.Request(data=request["data"])))
        probe.destroy_client(client)
        return {"success": result.success, "message": result.message} if result else {}
    if op == "param":
        client = probe.create_client(SetParameters, "/p3dx/set_parameters")
        if not client.wait_for_service(timeout_sec=WAIT):
            return {"error": "parameter service not found"}
        value = request["value"]
        if isinstance(value, float):
            pv = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
        else:
            pv = ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=value)
        call = SetParameters.Request(parameters=[Parameter(name=request["name"], value=pv)])
        result = _wait_future(client.call_async(call))
        probe.destroy_client(client)
        answer = result.results[0] if result else None
        return {"successful": answer.successful, "reason": answer.reason} if answer else {}
    if op == "diagnostics":  # a fresh one, published after this request
        with probe.lock:
            probe.diagnostics.clear()
        deadline = time.monotonic() + WAIT
        while time.monotonic() < deadline:
            with probe.lock:
                if probe.diagnostics:
                    status = probe.diagnostics[-1].status[0]
                    return {"name": status.name, "level": _level(status.level),
                            "message": status.message,
                            "values": {kv.key: kv.value for kv in status.values}}
            time.sleep(0.05)
        return {}
    return {"error": f"unknown op {op!r}"}


def _level(level: bytes | int) -> int:
    """DiagnosticStatus.level is a byte (bytes in rclpy)."""
    return level[0] if isinstance(level, bytes) else int(level)


def _odometry(received: float, msg: Odometry) -> dict[str, Any]:
    q = msg.pose.pose.orientation
    return {"received": received,
            "stamp": msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9,
            "frame_id": msg.header.frame_id, "child_frame_id": msg.child_frame_id,
            "x": msg.pose.pose.position.x, "y": msg.pose.pose.position.y,
            "q": [q.x, q.y, q.z, q.w], "linear": msg.twist.twist.linear.x,
            "pose_covariance": list(msg.pose.covariance),
            "twist_covariance": list(msg.twist.covariance)}


def main() -> None:
    """Answer requests from stdin until it closes."""
    rclpy.init()
    probe = Probe()
    executor = MultiThreadedExecutor(num_threads=2)
    executor.add_node(probe)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    print(json.dumps({"ready": True}), flush=True)
    for line in sys.stdin:
        print(json.dumps(handle(probe, json.loads(line))), flush=True)
    probe.halt()
    executor.shutdown()
    spinner.join(timeout=5)
    probe.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    main()
