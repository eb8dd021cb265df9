"""The app's calibration procedure: the motion runner, the link's profile, the demo's truth."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from p3dx_web.calibration.profile_store import ProfileStore
from p3dx_web.calibration.runs import TruthSource
from p3dx_web.calibration.session import Calibration
from p3dx_web.control.controller import RobotController
from p3dx_web.core.settings import Settings
from p3dx_web.core.types import Pose
from p3dx_web.motion.runner import MotionRunner, server_limits


def demo_truth(world: Callable[[], Pose | None]) -> TruthSource:
    """The emulated robot's true pose in its world frame (`DemoTruth.world`)."""
    def truth() -> Pose | None:
        return world()
    return truth


def make_calibration(app: Any, settings: Settings, controller: RobotController,
                     runner: MotionRunner) -> Calibration:
    """One procedure per app; it writes back to --profile only (never the packaged demo's)."""
    board = getattr(app.state, "demo", None)
    store = ProfileStore(controller.model, settings.profile)
    return Calibration(controller, runner, store,
                       demo_truth(board.truth.world) if board is not None else None,
                       server_limits(settings))
