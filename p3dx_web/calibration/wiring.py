"""The app's calibration procedure: the motion runner, the link's profile, the demo's truth."""

from __future__ import annotations

from typing import Any

from p3dx_web.calibration.profile_store import ProfileStore
from p3dx_web.calibration.runs import TruthSource
from p3dx_web.calibration.session import Calibration
from p3dx_web.control.controller import RobotController
from p3dx_web.core.settings import Settings
from p3dx_web.core.types import Pose
from p3dx_web.motion.runner import MotionRunner, server_limits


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
    store = ProfileStore(controller.model, settings.profile)
    return Calibration(controller, runner, store,
                       demo_truth(handle) if handle is not None else None,
                       server_limits(settings))
