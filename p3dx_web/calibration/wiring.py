"""The app's calibration procedure: the motion runner, the link's profile, the demo's truth."""

from __future__ import annotations

from typing import Any

from ..motion_runner import MotionRunner
from ..odometry import Pose
from ..robot import RobotController
from ..routers.motion import server_limits
from ..settings import Settings
from .profile_store import ProfileStore
from .runs import TruthSource
from .session import Calibration


def demo_truth(handle: Any) -> TruthSource:
    """The emulated robot's true pose (its world frame), read under the emulator's lock."""
    def truth() -> Pose | None:
        with handle.lock:
            world = handle.emulator.ground_truth
        return Pose(world.x, world.y, world.theta)
    return truth


def make_calibration(app: Any, settings: Settings, controller: RobotController,
                     runner: MotionRunner) -> Calibration:
    """One procedure per app; it writes back to --profile only (never the packaged demo's)."""
    handle = getattr(app.state, "emulator", None)
    store = ProfileStore(controller.link.followups, settings.profile)
    return Calibration(controller, runner, store,
                       demo_truth(handle) if handle is not None else None,
                       server_limits(settings))
