"""`SceneListener`: the 3D scene as an output of the event bus (odometry → robot and trail)."""

from __future__ import annotations

import time
from typing import Any

from p3dx_web.core import events
from p3dx_web.core.types import Pose
from p3dx_web.odometry.host import TruthFrame

TRUTH_PERIOD = 0.25
"""s: how often the demo's ground truth is drawn (a few Hz)."""


class SceneListener:
    """Moves the robot to the host's pose, adds the board's pose to its own trail, and in
    demo draws the ground-truth ghost in the odom frame of the last reset (which clears
    the trails)."""

    accepts: tuple[type[events.Event], ...] = (events.Odometry,)

    def __init__(self, scene: Any, emulator_handle: Any | None = None,
                 truth_frame: TruthFrame | None = None) -> None:
        self.scene = scene
        self._handle = emulator_handle
        self._truth_frame = truth_frame or TruthFrame()
        self._last_truth = 0.0
        self._resets: int | None = None

    def on_event(self, event: events.Event) -> None:
        """Draw the poses the message carries (and, every TRUTH_PERIOD, the truth)."""
        assert isinstance(event, events.Odometry)
        message = event.message
        resets = message.get("resets")
        if self._resets is not None and resets != self._resets:
            self.scene.clear_trail()  # a new odom frame: the old trail means nothing in it
            self._last_truth = 0.0
        self._resets = resets
        pose = message["pose"]
        self.scene.update_pose(pose["x"], pose["y"], pose["theta"])
        firmware = message.get("firmware")
        if firmware is not None:
            self.scene.update_firmware(firmware["x"], firmware["y"], firmware["theta"])
        now = time.monotonic()
        handle = self._handle
        if handle is not None and now - self._last_truth >= TRUTH_PERIOD:
            self._last_truth = now
            with handle.lock:
                truth = handle.emulator.ground_truth
            shown = self._truth_frame.apply(Pose(truth.x, truth.y, truth.theta))
            self.scene.update_truth(shown.x, shown.y, shown.theta)

    def stop(self) -> None:
        """Draw nothing more (viser stops after this)."""
        self._handle = None
