"""ROS 2 parameters and the mode service, seen from a plain rclpy node in another process.

In file order: Config first (a PID set is accepted), then the `run_mode` service puts the
robot in Run, where the firmware refuses configuration (the set fails with its result).
"""

from __future__ import annotations

import itertools

from fastapi.testclient import TestClient

from emulator.transport import EmulatorHandle
from protocol import MessageType
from tests.ros2.conftest import RosProbe, controller_of
from tests.waiting import wait_for
from tests.web.conftest import sent


def test_odometry_in_config_is_the_held_pose_at_a_low_rate_with_zero_twist(
    ros_client: TestClient, probe: RosProbe
) -> None:
    """No status answer in Config: the host pose (here set by a reset) still goes out, at
    the keeper's 5 Hz, not the poll's 50, with zero twist, so TF-building consumers keep it."""
    assert controller_of(ros_client).mode.value == "config"
    bridge = ros_client.app.state.ros2  # type: ignore[attr-defined]
    sent_before = bridge.counts["odometry_sent"]
    moved = ros_client.post("/api/odometry/reset", json={"x": 0.7, "y": 0.2, "theta": 0.0})
    assert moved.status_code == 200, moved.text
    got = [m for m in probe.ask("odometry", n=8)["messages"] if m["x"] == 0.7]
    assert len(got) >= 4
    assert all(m["linear"] == 0.0 and m["y"] == 0.2 for m in got)
    # zero, but unknown: the server cannot know the wheels stand (variance on the diagonal)
    assert all(m["twist_covariance"][0] == m["twist_covariance"][35] == 1e6 for m in got)
    assert all((m["frame_id"], m["child_frame_id"]) == ("odom", "base_link") for m in got)
    stamps = [m["stamp"] for m in got]
    assert stamps == sorted(stamps)
    # the keeper's ticks, a period apart (a loaded machine only spaces them more)
    assert all(later - earlier > 0.1 for earlier, later in itertools.pairwise(stamps))
    assert bridge.counts["odometry_sent"] >= sent_before + len(got)


def test_pid_parameter_set_in_config_is_sent_and_accepted(
    ros_client: TestClient, ros_board: EmulatorHandle, probe: RosProbe
) -> None:
    controller = controller_of(ros_client)
    assert controller.mode.value == "config"
    answer = probe.ask("param", name="pid.left.proportional", value=2.5)
    assert answer == {"successful": True, "reason": ""}
    assert controller.config.pid.left.proportional == 2.5
    pids = sent(ros_board, MessageType.Config_PID)
    assert pids[-1].left.proportional == 2.5
    assert pids[-1].right == controller.config.pid.right  # the rest kept as accepted
    pid = ros_client.get("/api/config/pid").json()
    assert pid["left"]["proportional"] == 2.5


def test_a_bad_geometry_parameter_is_refused_before_the_wire(
    ros_client: TestClient, ros_board: EmulatorHandle, probe: RosProbe
) -> None:
    before = len(sent(ros_board, MessageType.Config_Robot))
    answer = probe.ask("param", name="robot.baseline", value=-0.3)
    assert answer["successful"] is False
    assert answer["reason"].startswith("Invalid")
    assert len(sent(ros_board, MessageType.Config_Robot)) == before


def test_a_config_accepted_through_rest_shows_in_the_parameters(
    ros_client: TestClient, probe: RosProbe
) -> None:
    led = ros_client.get("/api/config/led").json()
    led["update_period"] = 750
    assert ros_client.put("/api/config/led", json=led).status_code == 200
    # setting the same value again through ROS 2 is accepted: the node knew the new one
    answer = probe.ask("param", name="led.update_period", value=750)
    assert answer["successful"] is True
    assert controller_of(ros_client).config.led.update_period == 750


def test_run_mode_service_then_pid_parameter_refused_with_the_firmware_result(
    ros_client: TestClient, ros_board: EmulatorHandle, probe: RosProbe
) -> None:
    controller = controller_of(ros_client)
    answer = probe.ask("call", service="/p3dx/run_mode", data=True)
    assert answer == {"success": True, "message": "Ok"}
    wait_for(lambda: controller.mode.value == "run", what="Run mode")
    accepted = controller.config.pid
    refused = probe.ask("param", name="pid.left.proportional", value=9.0)
    assert refused["successful"] is False
    assert refused["reason"] == "Error_Command_NotAvailable"  # the firmware's answer in Run
    assert sent(ros_board, MessageType.Config_PID)[-1].left.proportional == 9.0  # it went out
    assert controller.config.pid == accepted


def test_run_to_config_is_refused_before_the_wire_as_over_rest(
    ros_client: TestClient, ros_board: EmulatorHandle, probe: RosProbe
) -> None:
    controller = controller_of(ros_client)
    assert controller.mode.value == "run"
    before = len(sent(ros_board, MessageType.ModeChange_Config))
    answer = probe.ask("call", service="/p3dx/run_mode", data=False)
    assert answer["success"] is False
    assert answer["message"].startswith("Error_Command_NotAvailable: ")  # the server's guard
    assert len(sent(ros_board, MessageType.ModeChange_Config)) == before
    again = probe.ask("call", service="/p3dx/run_mode", data=True)
    assert again["success"] is True and "nothing sent" in again["message"]
