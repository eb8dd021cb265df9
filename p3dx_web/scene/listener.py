"""`SceneListener`: the 3D scene as an output of the event bus (odometry → robot and trail)."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from p3dx_web.core import events
from p3dx_web.core.types import Pose

TRUTH_PERIOD = 0.25
"""s: how often the demo's ground truth is drawn (a few Hz)."""


class SceneListener:
    """Moves the robot to the host's pose, adds the board's pose to its own trail, and in
    demo draws the ground-truth ghost in the odom frame of the last reset (which clears
    the trails)."""

    accepts: tuple[type[events.Event], ...] = (events.Odometry,)

    def __init__(self, scene: Any, truth: Callable[[], Pose | None] | None = None) -> None:
        """truth: the demo's true pose in the odom frame (`DemoTruth.odom`), or None."""
        self.scene = scene
        self._truth = truth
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
        truth = self._truth
        if truth is not None and now - self._last_truth >= TRUTH_PERIOD:
            self._last_truth = now
            shown = truth()
            if shown is not None:
                self.scene.update_truth(shown.x, shown.y, shown.theta)

    def stop(self) -> None:
        """Draw nothing more (viser stops after this)."""
        self._truth = None
