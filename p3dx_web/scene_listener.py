"""`SceneListener`: the 3D scene as an output of the event bus (odometry → robot and trail)."""

from __future__ import annotations

import time
from typing import Any

from . import events

TRUTH_PERIOD = 0.25
"""s: how often the demo's ground truth is drawn (a few Hz)."""


class SceneListener:
    """Moves the scene's robot on every odometry message; in demo, the ground-truth ghost too."""

    accepts: tuple[type[events.Event], ...] = (events.Odometry,)

    def __init__(self, scene: Any, emulator_handle: Any | None = None) -> None:
        self.scene = scene
        self._handle = emulator_handle
        self._last_truth = 0.0

    def on_event(self, event: events.Event) -> None:
        """Draw the pose the message carries (and, every TRUTH_PERIOD, the truth)."""
        assert isinstance(event, events.Odometry)
        pose = event.message["pose"]
        self.scene.update_pose(pose["x"], pose["y"], pose["theta"])
        now = time.monotonic()
        handle = self._handle
        if handle is not None and now - self._last_truth >= TRUTH_PERIOD:
            self._last_truth = now
            with handle.lock:
                truth = handle.emulator.ground_truth
            self.scene.update_truth(truth.x, truth.y, truth.theta)

    def stop(self) -> None:
        """Draw nothing more (viser stops after this)."""
        self._handle = None
