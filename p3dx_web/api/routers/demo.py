"""Demo-only endpoints: power-cycle the emulated board (the real robot's reset button)."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, HTTPException, Request

from p3dx_web.api.deps import AppSettings, Controller
from p3dx_web.demo.board import BoardGone, BoardRefused

router = APIRouter(prefix="/api/demo", tags=["demo"])


@router.post("/power-cycle", responses={404: {"description": "not in demo mode"},
                                        409: {"description": "the emulator cannot do it"},
                                        503: {"description": "robot link down, or the demo "
                                                           "board's process not running"}})
async def power_cycle(request: Request, controller: Controller,
                      settings: AppSettings) -> dict[str, Any]:
    """Reset the emulated board (power-up state: Config, default gains, motors off); the
    server then re-learns the mode and pushes the profile. Nothing moves because of it."""
    board = getattr(request.app.state, "demo", None)
    if not settings.demo or board is None:
        raise HTTPException(404, "only in demo mode (--demo): reset a real board with its button")
    if not board.alive:
        raise HTTPException(503, "the demo board's process is not running (like an unplugged "
                                 "board): restart the server")
    try:
        await controller.power_cycle(board.power_cycle)
    except BoardGone as exc:
        raise HTTPException(503, f"{exc}: restart the server") from None
    except BoardRefused as exc:
        raise HTTPException(409, str(exc)) from None
    return {"power_cycled": True, "mode": controller.mode.value,
            "emergency": controller.emergency_state(), "warnings": controller.warnings()}
