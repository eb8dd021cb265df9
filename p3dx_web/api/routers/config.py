"""Robot, PID and LED configuration: PUT sends it (Config mode only), GET the last accepted.

GET returns what the firmware last accepted; until something is accepted that is the
firmware's power-up defaults (the board cannot be read back).
"""

from __future__ import annotations

from fastapi import APIRouter

from p3dx_web.api.deps import Controller, ok_or_raise
from p3dx_web.control.controller import RobotController
from p3dx_web.core.schemas import LedConfig, PidConfig, RobotConfig
from p3dx_web.safety.firmware_guard import mode_change_refusal
from p3dx_web.safety.mode import RobotMode
from protocol import Request, Response, Result

router = APIRouter(prefix="/api/config", tags=["config"])
CONFIG_ONLY = "the firmware takes configuration in Config mode only, and the board is in {mode}"


def outside_config(controller: RobotController) -> str | None:
    """Why a configuration the firmware answered NotAvailable to was refused: its mode, and
    how to get to Config (the mode change's own explanation); None in Config."""
    mode = controller.mode
    if mode is RobotMode.CONFIG:
        return None
    if mode is RobotMode.EMERGENCY:
        return (CONFIG_ONLY.format(mode="Emergency") + ": release the e-stop (it goes back "
                "to the mode before), and configure in Config")
    refusal = mode_change_refusal(controller.settings.firmware, "config", mode)
    where = "Run" if mode is RobotMode.RUN else "a mode not known yet"
    if refusal is None:
        return (CONFIG_ONLY.format(mode=where)
                + ': switch to Config first (POST /api/mode {"mode": "config"})')
    return CONFIG_ONLY.format(mode=where) + "; " + refusal.removeprefix("not sent: ")


async def configure(controller: RobotController, request: Request) -> Response:
    """Send one Config_* request; 409 with the firmware's result (and why) unless Ok."""
    answer = await controller.request(request)
    detail = None
    if answer.result == Result.Error_Command_NotAvailable:
        detail = outside_config(controller)
    return ok_or_raise(answer, detail)


@router.get("/robot")
async def get_robot(controller: Controller) -> RobotConfig:
    """The last accepted robot geometry (power-up defaults until one is accepted)."""
    return RobotConfig.of(controller.config.robot)


@router.put("/robot", responses={409: {"description": "refused by the firmware"}})
async def put_robot(body: RobotConfig, controller: Controller) -> RobotConfig:
    """Send Config_Robot; 409 with the firmware's result unless it is Ok."""
    await configure(controller, body.to_message())
    return RobotConfig.of(controller.config.robot)


@router.get("/pid")
async def get_pid(controller: Controller) -> PidConfig:
    """The last accepted PID gains (power-up defaults until some are accepted)."""
    return PidConfig.of(controller.config.pid)


@router.put("/pid", responses={409: {"description": "refused by the firmware"}})
async def put_pid(body: PidConfig, controller: Controller) -> PidConfig:
    """Send Config_PID; 409 with the firmware's result unless it is Ok."""
    await configure(controller, body.to_message())
    return PidConfig.of(controller.config.pid)


@router.get("/led")
async def get_led(controller: Controller) -> LedConfig:
    """The last accepted battery LED settings (power-up defaults until some are accepted)."""
    return LedConfig.of(controller.config.led)


@router.put("/led", responses={409: {"description": "refused by the firmware"}})
async def put_led(body: LedConfig, controller: Controller) -> LedConfig:
    """Send Config_LED; 409 with the firmware's result unless it is Ok."""
    await configure(controller, body.to_message())
    return LedConfig.of(controller.config.led)
