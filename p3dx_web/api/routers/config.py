"""Robot, PID and LED configuration: PUT sends it (Config mode only), GET the last accepted.

GET returns what the firmware last accepted; until something is accepted that is the
firmware's power-up defaults (the board cannot be read back).
"""

from __future__ import annotations

from fastapi import APIRouter

from p3dx_web.api.deps import Controller, ok_or_raise
from p3dx_web.core.schemas import LedConfig, PidConfig, RobotConfig

router = APIRouter(prefix="/api/config", tags=["config"])


@router.get("/robot")
async def get_robot(controller: Controller) -> RobotConfig:
    """The last accepted robot geometry (power-up defaults until one is accepted)."""
    return RobotConfig.of(controller.config.robot)


@router.put("/robot", responses={409: {"description": "refused by the firmware"}})
async def put_robot(body: RobotConfig, controller: Controller) -> RobotConfig:
    """Send Config_Robot; 409 with the firmware's result unless it is Ok."""
    ok_or_raise(await controller.request(body.to_message()))
    return RobotConfig.of(controller.config.robot)


@router.get("/pid")
async def get_pid(controller: Controller) -> PidConfig:
    """The last accepted PID gains (power-up defaults until some are accepted)."""
    return PidConfig.of(controller.config.pid)


@router.put("/pid", responses={409: {"description": "refused by the firmware"}})
async def put_pid(body: PidConfig, controller: Controller) -> PidConfig:
    """Send Config_PID; 409 with the firmware's result unless it is Ok."""
    ok_or_raise(await controller.request(body.to_message()))
    return PidConfig.of(controller.config.pid)


@router.get("/led")
async def get_led(controller: Controller) -> LedConfig:
    """The last accepted battery LED settings (power-up defaults until some are accepted)."""
    return LedConfig.of(controller.config.led)


@router.put("/led", responses={409: {"description": "refused by the firmware"}})
async def put_led(body: LedConfig, controller: Controller) -> LedConfig:
    """Send Config_LED; 409 with the firmware's result unless it is Ok."""
    ok_or_raise(await controller.request(body.to_message()))
    return LedConfig.of(controller.config.led)
