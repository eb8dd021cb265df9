"""`DemoTruth`: the emulated robot's true pose, read in one place for every output."""

from __future__ import annotations

import threading
from collections.abc import Callable

from p3dx_web.core.types import Pose
from p3dx_web.odometry.host import TruthFrame


class DemoTruth:
    """The emulator's true pose in its world, and in the odom frame of the last reset.

    `sample` gives the newest true pose in the emulator's world (None before the first);
    the scene, Foxglove, the recording, calibration and /api/state all read it here.
    """

    def __init__(self, sample: Callable[[], Pose | None]) -> None:
        self._sample = sample
        self._frame = TruthFrame()
        self._lock = threading.Lock()

    def world(self) -> Pose | None:
        """The true pose in the emulator's world (its frame since power-up of the robot)."""
        return self._sample()

    def odom(self) -> Pose | None:
        """The true pose in the odom frame of the last reset."""
        world = self._sample()
        if world is None:
            return None
        with self._lock:
            return self._frame.apply(world)

    def rebase(self, pose: Pose) -> None:
        """At an odometry reset: the true pose now is the host's new pose in the odom frame."""
        world = self._sample()
        if world is not None:
            with self._lock:
                self._frame.rebase(world, pose)
