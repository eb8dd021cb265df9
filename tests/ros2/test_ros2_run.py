"""The ROS 2 drop-in in Run mode, from a plain rclpy node in another process.

Odometry (one message per status answer, REP-105 frames, quaternion from θ, covariance),
Twist driving the emulated robot and stopping after the ROS 2 timeout, teleop outranking
ROS 2, the e-stop services, and diagnostics. Waits are wide: DDS discovery can be slow.
"""

from __future__ import annotations

import math
import time
from typing import Any

import pytest
from fastapi.testclient import TestClient

from emulator.transport import EmulatorHandle
from protocol import MessageType
from tests.ros2.conftest import RosProbe, controller_of, to_run
from tests.waiting import OdometryCollector, wait_for
from tests.web.conftest import BASE_URL, sent

SAME_ORIGIN = {"origin": BASE_URL, "host": BASE_URL.split("//")[1]}



def truth(board: EmulatorHandle) -> tuple[float, float, float]:
    """The emulated robot's true pose."""
    with board.lock:
        pose = board.emulator.ground_truth
    return pose.x, pose.y, pose.theta


def moved(now: dict[str, Any], then: dict[str, Any]) -> float:
    """Distance between two odometry messages' positions."""
    return math.hypot(now["pose"]["x"] - then["pose"]["x"], now["pose"]["y"] - then["pose"]["y"])


def wait_at_rest(board: EmulatorHandle) -> tuple[float, float, float]:
    """Wait until the true pose stops changing (the robot may coast a little) and return it."""
    last = [truth(board)]

    def still() -> bool:
        time.sleep(0.3)
        now, before = truth(board), last[0]
        last[0] = now
        return all(abs(a - b) < 1e-4 for a, b in zip(now, before, strict=True))

    wait_for(still, timeout=20.0, what="the robot at rest")
    return last[0]


@pytest.fixture(autouse=True)
def in_run(ros_client: TestClient, probe: RosProbe) -> None:
    """Every test here starts in Run, released, with nothing driving."""
    probe.ask("halt")
    controller = controller_of(ros_client)
    if controller.model.latch.latched:
        ros_client.post("/api/emergency", json={"active": False})
    to_run(ros_client)
    wait_for(lambda: controller.arbiter.active_source(time.monotonic()) is None,
             timeout=10.0, what="nothing driving")


def test_odometry_one_message_per_status_answer_with_rep105_frames(
    ros_client: TestClient, probe: RosProbe
) -> None:
    controller = controller_of(ros_client)
    probe.ask("drive", linear=0.0, angular=0.8, hz=20.0)  # turning: the ticks change
    wait_for(lambda: controller.wire_command.source == "ros2", timeout=60.0, what="ROS 2 turning")
    recorder = OdometryCollector()
    controller.bus.add_listener(recorder)
    try:
        got = probe.ask("odometry", n=60)["messages"]
    finally:
        controller.bus.remove_listener(recorder)
        probe.ask("halt")
    assert len(got) >= 60
    by_stamp = {m["stamp"]: m for m in recorder.messages}
    stamps = sorted(by_stamp)
    got = [m for m in got if m["stamp"] >= stamps[0] - 1e-6]  # not older than the recorder
    assert len(got) >= 50
    first = stamps.index(min(stamps, key=lambda s: abs(s - got[0]["stamp"])))
    published = stamps[first:first + len(got)]
    received = [m["stamp"] for m in got]
    # every status answer became exactly one message, in order, stamped when it arrived
    assert received == pytest.approx(published, abs=1e-6)
    for ros in got:
        api = by_stamp[min(by_stamp, key=lambda s: abs(s - ros["stamp"]))]
        assert (ros["frame_id"], ros["child_frame_id"]) == ("odom", "base_link")
        theta = api["pose"]["theta"]
        assert ros["q"] == pytest.approx([0.0, 0.0, math.sin(theta / 2), math.cos(theta / 2)],
                                         abs=1e-6)
        assert (ros["x"], ros["y"]) == pytest.approx((api["pose"]["x"], api["pose"]["y"]))
        assert len(ros["pose_covariance"]) == len(ros["twist_covariance"]) == 36
        for part in ("pose", "twist"):  # the host estimate's when it has one, else zeros
            expected = api[part].get("covariance") or [0.0] * 36
            assert ros[f"{part}_covariance"] == pytest.approx(expected)
    # (the board's heading hardly ever changes, firmware.md item 3: θ ≠ 0 and a real
    # covariance are covered in test_ros2_node.py, straight into the node)


def test_twist_at_20_hz_drives_the_robot_and_it_stops_after_the_timeout(
    ros_client: TestClient, ros_board: EmulatorHandle, probe: RosProbe
) -> None:
    controller = controller_of(ros_client)
    start = truth(ros_board)
    start_odometry = wait_for(lambda: controller.latest_odometry, what="odometry")
    probe.ask("drive", linear=0.3, angular=0.0, hz=20.0)
    wait_for(lambda: controller.wire_command.source == "ros2", timeout=60.0,
             what="ROS 2 driving (discovery)")
    wait_for(lambda: truth(ros_board)[0] - start[0] > 0.1, timeout=30.0,
             what="the robot moved forward")
    # and the odometry saw it (its velocity can read 0 on one answer: firmware.md item 3)
    wait_for(lambda: moved(controller.latest_odometry, start_odometry) > 0.05,
             timeout=30.0, what="odometry moved")
    probe.ask("halt")  # stops publishing: no zero is sent by the probe
    wait_for(lambda: controller.arbiter.active_source(time.monotonic()) is None,
             timeout=10.0, what="the ROS 2 command expired")
    wait_for(lambda: controller.wire_command.linear == 0.0, timeout=10.0, what="zero on the wire")
    last = sent(ros_board, MessageType.Run_SetVelocity)[-1]
    assert (last.linear, last.angular) == (0.0, 0.0)
    wait_at_rest(ros_board)


def test_browser_teleop_preempts_ros2_and_ros2_resumes_after_it_leaves(
    ros_client: TestClient, probe: RosProbe
) -> None:
    controller = controller_of(ros_client)
    probe.ask("drive", linear=0.3, angular=0.0, hz=20.0)
    wait_for(lambda: controller.wire_command.source == "ros2", timeout=60.0, what="ROS 2 driving")
    with ros_client.websocket_connect("/ws/teleop", headers=SAME_ORIGIN) as teleop:
        deadline = time.monotonic() + 20.0
        while time.monotonic() < deadline:  # teleop at 20 Hz until its ramp reaches 0.5 rad/s
            teleop.send_json({"linear": 0.0, "angular": 0.5})
            wire = controller.wire_command
            if (wire.source, wire.linear, wire.angular) == ("teleop", 0.0, 0.5):
                break
            time.sleep(0.05)
        wire = controller.wire_command
        assert (wire.source, wire.linear, wire.angular) == ("teleop", 0.0, 0.5)
        assert controller.arbiter.output_source == "teleop"
    # teleop's client left: its command ended at once, ROS 2 (still publishing) drives again
    wait_for(lambda: controller.wire_command.source == "ros2", timeout=10.0, what="ROS 2 again")
    probe.ask("halt")


def test_estop_service_latches_ros2_commands_move_nothing_and_release_needs_new_commands(
    ros_client: TestClient, ros_board: EmulatorHandle, probe: RosProbe
) -> None:
    controller = controller_of(ros_client)
    answer = probe.ask("call", service="/p3dx/emergency_stop", data=True)
    assert answer == {"success": True, "message": "Ok"}
    assert controller.model.latch.latched and controller.model.latch.source == "ros2"
    wait_for(lambda: controller.mode.value == "emergency", what="firmware in Emergency")
    moves_before = [m for m in sent(ros_board, MessageType.Run_SetVelocity) if m.linear != 0.0]
    bridge = ros_client.app.state.ros2  # type: ignore[attr-defined]
    refusals = bridge.counts["commands_refused"]
    rest = wait_at_rest(ros_board)
    probe.ask("drive", linear=0.3, angular=0.0, hz=20.0)
    wait_for(lambda: bridge.counts["commands_refused"] >= refusals + 20, timeout=60.0,
             what="ROS 2 commands arriving (and refused)")
    assert controller.model.latch.latched
    moves_after = [m for m in sent(ros_board, MessageType.Run_SetVelocity) if m.linear != 0.0]
    assert moves_after == moves_before
    assert truth(ros_board) == pytest.approx(rest, abs=1e-3)
    probe.ask("halt")
    release = probe.ask("call", service="/p3dx/emergency_stop", data=False)
    assert release == {"success": True, "message": "Ok"}
    assert not controller.model.latch.latched
    wait_for(lambda: controller.mode.value == "run", what="back in Run")


def test_diagnostics_at_1_hz_carry_link_mode_and_estop(probe: RosProbe) -> None:
    status = probe.ask("diagnostics")
    assert status["name"] == "p3dx: robot link"
    assert status["values"]["connected"] == "True"
    assert status["values"]["mode"] == "run"
    assert status["level"] == 0  # OK: connected, released
    for key in ("crc_errors", "timeouts", "rtt_ms", "estop_latched", "tx_frames"):
        assert key in status["values"]
