"""Operations every control surface shares (REST, Foxglove, ROS 2): one rule, one place."""

from __future__ import annotations

from p3dx_web.control.controller import CommandRefused, RobotController
from p3dx_web.safety.firmware_guard import mode_change_refusal
from protocol import ModeChangeConfig, ModeChangeRun, Response


async def change_mode(controller: RobotController, mode: str) -> Response | None:
    """ModeChange_Run or ModeChange_Config after the server's own checks.

    None when the board is already in mode (nothing sent); CommandRefused when the server
    refuses before the wire (Run → Config on the stock firmware).
    """
    if controller.link.connected and controller.mode.value == mode:
        return None
    if controller.link.connected:
        refusal = mode_change_refusal(controller.settings.firmware, mode, controller.mode)
        if refusal is not None:
            raise CommandRefused(refusal)
    request = ModeChangeRun() if mode == "run" else ModeChangeConfig()
    return await controller.request(request)


def already(mode: str) -> str:
    """The note for a mode request that needed nothing."""
    return f"already in {mode} mode; nothing sent"



def stopped_again(controller: RobotController, active: bool) -> str | None:
    """After an e-stop release: why the server latched it again at once (the release took a
    board that may drive into Config), or None if it did not."""
    latch = controller.model.latch
    if active or not (latch.latched and latch.source == "firmware"):
        return None
    hazard = controller.model.hazard
    return hazard.message if hazard is not None else "the release was stopped again by the server"


def needs_board_reset(controller: RobotController) -> bool:
    """Whether a release now waits for the operator to say the board was reset."""
    hazard = controller.model.hazard
    return hazard is not None and hazard.may_drive
