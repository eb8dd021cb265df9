"""Operations every control surface shares (REST, Foxglove, ROS 2): one rule, one place."""

from __future__ import annotations

from protocol import ModeChangeConfig, ModeChangeRun, Response

from .robot import RobotController


async def change_mode(controller: RobotController, mode: str) -> Response:
    """ModeChange_Run or ModeChange_Config through the link, after the server's own checks."""
    request = ModeChangeRun() if mode == "run" else ModeChangeConfig()
    return await controller.request(request)
