"""The ROS 2 node `p3dx` (child process; the only module that imports rclpy).

`python -m p3dx_web.ros2.node [--ros-args ...]`, started by `bridge.py` with the environment
of `environment.py`. It talks to the server over its stdin/stdout, one JSON object a line
(`bridge.py`): odometry, diagnostics and accepted configuration come in; Twist commands,
service calls and parameter sets go out, each call answered with the firmware's result.
The original node's names are the defaults: `odometry`, `p3dx_command_velocity`.
"""

from __future__ import annotations

import contextlib
import json
import os
import sys
import threading
from typing import Any, BinaryIO, cast

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_srvs.srv import SetBool

from p3dx_web.ros2.params import flatten, split

CALL_TIMEOUT = 5.0
"""s a service or parameter set waits for the server's answer (a firmware answer is ~10 ms)."""
NICENESS = 5
"""Added to the node's nice value: on a busy machine the kernel serves the server's link first."""
UNKNOWN_VARIANCE = 1e6
"""(m/s)², (rad/s)²: a twist nobody measured, which a filter must not trust."""
HELD_TWIST: dict[str, Any] = {
    "linear": 0.0, "angular": 0.0,
    "covariance": [UNKNOWN_VARIANCE if i % 7 == 0 else 0.0 for i in range(36)],
}
"""The twist of a held pose (no status answer: Config, Emergency, a silent board): zero, as
drivers publish it, but with a huge variance: the server does not know that the wheels stand
(a silent board in Run, or one driving in Config after the user button's long press)."""
LEVELS = {"ok": DiagnosticStatus.OK, "warn": DiagnosticStatus.WARN,
          "error": DiagnosticStatus.ERROR}

try:  # /tf only where tf2_msgs is installed (it is not among the wheels on the index)
    from geometry_msgs.msg import TransformStamped
    from tf2_msgs.msg import TFMessage
except ImportError:
    TFMessage = None


class Calls:
    """Requests to the server that wait for its answer (from any executor thread)."""

    def __init__(self, out: BinaryIO) -> None:
        self._out = out
        self._lock = threading.Lock()
        self._next = 0
        self._waiting: dict[int, tuple[threading.Event, list[dict[str, Any]]]] = {}

    def send(self, message: dict[str, Any]) -> None:
        """Write one line to the server."""
        data = (json.dumps(message) + "\n").encode()
        with self._lock:
            self._out.write(data)

    def call(self, message: dict[str, Any]) -> dict[str, Any]:
        """Send message with an id and wait for the reply (ok False with a reason on timeout)."""
        done, box = threading.Event(), list[dict[str, Any]]()
        with self._lock:
            self._next += 1
            ident = self._next
            self._waiting[ident] = (done, box)
        self.send({**message, "id": ident})
        if not done.wait(CALL_TIMEOUT):
            with self._lock:
                self._waiting.pop(ident, None)
            return {"ok": False, "result": "Timeout", "detail": "the server did not answer"}
        return box[0]

    def reply(self, message: dict[str, Any]) -> None:
        """A reply came in: wake its caller."""
        with self._lock:
            waiting = self._waiting.pop(int(message.get("id", -1)), None)
        if waiting is not None:
            waiting[1].append(message)
            waiting[0].set()


class P3dxNode(Node):
    """Odometry, diagnostics, /tf out; velocity, e-stop, mode and configuration in."""

    def __init__(self, calls: Calls, config: dict[str, dict[str, Any]]) -> None:
        super().__init__("p3dx")
        self.calls = calls
        self._local = threading.local()
        self.frame_id = self.declare_parameter("frame_id", "odom").value
        self.child_frame_id = self.declare_parameter("child_frame_id", "base_link").value
        for kind, values in config.items():
            for name, value in flatten(kind, values).items():
                self.declare_parameter(name, value)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.odometry = self.create_publisher(Odometry, "odometry", 10)
        self._odometry_message = Odometry()
        self.diagnostics = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.tf = self.create_publisher(TFMessage, "/tf", 10) if TFMessage else None
        commands = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
        self.create_subscription(Twist, "p3dx_command_velocity", self._on_twist, commands,
                                 callback_group=MutuallyExclusiveCallbackGroup())
        services = MutuallyExclusiveCallbackGroup()
        self.create_service(SetBool, "~/emergency_stop", self._on_estop, callback_group=services)
        self.create_service(SetBool, "~/run_mode", self._on_mode, callback_group=services)

    # ---- in from ROS 2 ----

    def _on_twist(self, twist: Twist) -> None:
        self.calls.send({"t": "twist", "linear": twist.linear.x, "angular": twist.angular.z})

    def _on_estop(self, request: SetBool.Request, response: SetBool.Response) -> Any:
        return _answer(self.calls.call({"t": "estop", "active": bool(request.data)}), response)

    def _on_mode(self, request: SetBool.Request, response: SetBool.Response) -> Any:
        mode = "run" if request.data else "config"
        return _answer(self.calls.call({"t": "mode", "mode": mode}), response)

    def _on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        if getattr(self._local, "from_server", False):
            return SetParametersResult(successful=True)
        changes: dict[str, dict[str, Any]] = {}
        for parameter in parameters:
            if parameter.name in ("frame_id", "child_frame_id"):
                continue
            try:
                kind, _ = split(parameter.name)
            except ValueError:
                continue
            changes.setdefault(kind, {})[parameter.name] = parameter.value
        for kind, values in changes.items():  # one Config_* request per kind
            prefixed = cast(dict[str, Parameter], self.get_parameters_by_prefix(kind))
            current = {f"{kind}.{key}": p.value for key, p in prefixed.items()}
            answer = self.calls.call({"t": "config", "kind": kind,
                                      "values": {**current, **values}})
            if not answer.get("ok"):
                return SetParametersResult(successful=False, reason=_reason(answer))
        return SetParametersResult(successful=True)

    # ---- out to ROS 2 (called on the pipe reader's thread) ----

    def publish_odometry(self, message: dict[str, Any]) -> None:
        """One API odometry message as nav_msgs/Odometry (and /tf when it can)."""
        msg = self._odometry_message  # reused: only the reader thread publishes odometry
        stamp = message["stamp"]
        msg.header.stamp.sec = int(stamp)
        msg.header.stamp.nanosec = int((stamp - int(stamp)) * 1e9)
        msg.header.frame_id = self.frame_id
        msg.child_frame_id = self.child_frame_id
        pose, twist = message["pose"], message["twist"] or HELD_TWIST  # held: zero, unknown
        msg.pose.pose.position.x = float(pose["x"])
        msg.pose.pose.position.y = float(pose["y"])
        q = pose["orientation"]
        msg.pose.pose.orientation.x = float(q["x"])
        msg.pose.pose.orientation.y = float(q["y"])
        msg.pose.pose.orientation.z = float(q["z"])
        msg.pose.pose.orientation.w = float(q["w"])
        msg.twist.twist.linear.x = float(twist["linear"])
        msg.twist.twist.angular.z = float(twist["angular"])
        for source, target in ((pose, msg.pose), (twist, msg.twist)):
            covariance = source.get("covariance")
            if isinstance(covariance, list) and len(covariance) == 36:
                target.covariance = [float(c) for c in covariance]
            elif target.covariance.any():
                target.covariance = [0.0] * 36  # unknown again
        self.odometry.publish(msg)
        if self.tf is not None:
            transform = TransformStamped()
            transform.header = msg.header
            transform.child_frame_id = msg.child_frame_id
            transform.transform.translation.x = msg.pose.pose.position.x
            transform.transform.translation.y = msg.pose.pose.position.y
            transform.transform.rotation = msg.pose.pose.orientation
            self.tf.publish(TFMessage(transforms=[transform]))

    def publish_diagnostics(self, message: dict[str, Any]) -> None:
        """The server's 1 Hz link summary as one DiagnosticStatus."""
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        status = DiagnosticStatus(level=LEVELS.get(message["level"], DiagnosticStatus.ERROR),
                                  name="p3dx: robot link", message=message["message"],
                                  hardware_id=message["hardware_id"])
        status.values = [KeyValue(key=k, value=str(v)) for k, v in message["values"].items()]
        array.status = [status]
        self.diagnostics.publish(array)

    def accept_config(self, kind: str, values: dict[str, Any]) -> None:
        """The firmware accepted a configuration (from any client): mirror it in parameters."""
        updates = [Parameter(name, value=value) for name, value in flatten(kind, values).items()
                   if self.has_parameter(name)]
        self._local.from_server = True
        try:
            self.set_parameters(updates)
        finally:
            self._local.from_server = False


def _reason(answer: dict[str, Any]) -> str:
    """The firmware's result name, with the server's detail when it has one."""
    detail = answer.get("detail")
    return f"{answer.get('result')}: {detail}" if detail else str(answer.get("result"))


def _answer(answer: dict[str, Any], response: Any) -> Any:
    response.success = bool(answer.get("ok"))
    response.message = _reason(answer)
    return response


def _read(node: P3dxNode, source: BinaryIO) -> None:
    """Until the server closes the pipe, hand each line to the node."""
    for line in source:
        message = json.loads(line)
        kind = message.get("t")
        if kind == "odom":
            node.publish_odometry(message["m"])
        elif kind == "reply":
            node.calls.reply(message)
        elif kind == "diag":
            node.publish_diagnostics(message)
        elif kind == "config":
            node.accept_config(message["kind"], message["values"])


def _spin(executor: MultiThreadedExecutor) -> None:
    with contextlib.suppress(KeyboardInterrupt, ExternalShutdownException):
        executor.spin()


def main() -> int:
    """Run the node until the server closes the pipe (or SIGINT/SIGTERM)."""
    with contextlib.suppress(OSError):
        os.nice(NICENESS)
    out = os.fdopen(os.dup(1), "wb", buffering=0)
    os.dup2(2, 1)  # anything a library prints goes to stderr, never into the pipe
    source = sys.stdin.buffer
    hello = json.loads(source.readline() or "{}")
    rclpy.init(args=sys.argv)
    calls = Calls(out)
    node = P3dxNode(calls, hello.get("config", {}))
    executor = MultiThreadedExecutor(num_threads=3)
    executor.add_node(node)
    spinner = threading.Thread(target=_spin, args=(executor,), name="p3dx-spin", daemon=True)
    spinner.start()
    calls.send({"t": "ready", "name": node.get_fully_qualified_name(), "tf": bool(TFMessage)})
    try:
        _read(node, source)  # returns when the server closes the pipe
    except KeyboardInterrupt:
        pass
    finally:
        executor.shutdown()
        spinner.join(timeout=5.0)  # a spinning thread left behind aborts the interpreter's exit
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
