"""The scene draws the host's pose; the board's pose is a second trail behind a toggle."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import viser

from emulator import Emulator, physics
from p3dx_web.core import events
from p3dx_web.core.types import Pose
from p3dx_web.demo.truth import DemoTruth
from p3dx_web.scene.listener import SceneListener
from p3dx_web.scene.viser_scene import RobotScene
from tests.web.test_scene import VirtualClock, clock, server  # noqa: F401  (fixtures)


def message(x: float, board_x: float, resets: int = 0) -> dict[str, Any]:
    return {"pose": {"x": x, "y": 0.0, "theta": 0.0},
            "firmware": {"x": board_x, "y": 0.0, "theta": 0.0}, "resets": resets}


def test_board_trail_is_hidden_until_toggled(server: viser.ViserServer,  # noqa: F811
                                             clock: VirtualClock) -> None:  # noqa: F811
    scene = RobotScene(server, show_truth=False, clock=clock)
    assert scene.firmware_checkbox.value is False
    assert not scene.firmware.trail_view.root.visible
    for i in range(20):
        clock.now += 0.02
        scene.update_firmware(i * 0.05, 0.0, 0.0)
    scene.flush()
    assert scene.firmware.trail_view.trail.point_count > 1
    scene.set_firmware_visible(True)
    assert scene.firmware.trail_view.root.visible
    scene.set_trail_visible(False)
    assert not scene.firmware.trail_view.root.visible


def test_listener_draws_host_pose_board_trail_and_truth_in_the_odom_frame(
        server: viser.ViserServer, clock: VirtualClock) -> None:  # noqa: F811
    scene = RobotScene(server, show_truth=True, clock=clock)
    board = Emulator()
    board.body.pose = physics.Pose(2.0, 0.0, 0.0)  # where the physical robot stands
    truth = DemoTruth(lambda: Pose(board.ground_truth.x, board.ground_truth.y,
                                   board.ground_truth.theta))
    listener = SceneListener(scene, truth.odom)
    listener.on_event(events.Odometry(0.0, message(1.0, 0.5)))
    scene.flush()
    np.testing.assert_allclose(scene.odometry.frame.position, (1.0, 0.0, 0.0))
    assert scene.firmware.pose == (0.5, 0.0, 0.0)
    assert scene.truth is not None
    np.testing.assert_allclose(scene.truth.frame.position, (2.0, 0.0, 0.0))
    truth.rebase(Pose(0.0, 0.0, math.pi / 2))  # a reset to (0, 0, 90°)
    listener.on_event(events.Odometry(0.0, message(0.0, 0.5, resets=1)))
    scene.flush()
    assert scene.trail.point_count == 1, "a reset starts a new trail"
    np.testing.assert_allclose(scene.truth.frame.position, (0.0, 0.0, 0.0), atol=1e-12)
    board.body.pose = physics.Pose(3.0, 0.0, 0.0)
    shown = truth.odom()
    assert shown is not None
    assert (round(shown.x, 9), round(shown.y, 9), shown.theta) == (0.0, 1.0, math.pi / 2)
