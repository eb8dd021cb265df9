"""A ROS 2 node that dies mid-drive stops the robot at once and leaves the server running."""

from __future__ import annotations

import os
import signal

from fastapi.testclient import TestClient

from emulator.transport import EmulatorHandle
from protocol import MessageType
from tests.ros2.conftest import RosProbe, controller_of, to_run
from tests.waiting import wait_for
from tests.web.conftest import sent

SERVER_SETTINGS = {"ros2_command_timeout": 10.0}
"""Long: only the node's death can end the command within the test's waits."""


def test_killed_node_releases_its_command_and_zero_goes_out(
    ros_client: TestClient, ros_board: EmulatorHandle, probe: RosProbe
) -> None:
    controller = controller_of(ros_client)
    bridge = ros_client.app.state.ros2  # type: ignore[attr-defined]
    to_run(ros_client)
    probe.ask("drive", linear=0.3, angular=0.0, hz=20.0)
    wait_for(lambda: controller.wire_command.source == "ros2", timeout=60.0, what="ROS 2 driving")
    os.kill(bridge.process.pid, signal.SIGKILL)  # the node the server started for this test
    wait_for(lambda: bridge.process.returncode is not None, timeout=5.0, what="the node gone")
    wait_for(lambda: controller.wire_command.linear == 0.0, timeout=5.0, what="zero on the wire")
    assert controller.arbiter.output_source is None
    last = sent(ros_board, MessageType.Run_SetVelocity)[-1]
    assert (last.linear, last.angular) == (0.0, 0.0)
    assert ros_client.get("/api/health").json()["link_connected"] is True
    probe.ask("halt")
