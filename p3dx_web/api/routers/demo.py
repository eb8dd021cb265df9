"""Demo-only endpoints: power-cycle the emulated board (the real robot's reset button)."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, HTTPException, Request

from p3dx_web.api.deps import AppSettings, Controller

router = APIRouter(prefix="/api/demo", tags=["demo"])


@router.post("/power-cycle", responses={404: {"description": "not in demo mode"},
                                        409: {"description": "the emulator cannot do it"},
                                        503: {"description": "robot link down"}})
async def power_cycle(request: Request, controller: Controller,
                      settings: AppSettings) -> dict[str, Any]:
    """Reset the emulated board (power-up state: Config, default gains, motors off); the
    server then re-learns the mode and pushes the profile. Nothing moves because of it."""
    handle = getattr(request.app.state, "emulator", None)
    if not settings.demo or handle is None:
        raise HTTPException(404, "only in demo mode (--demo): reset a real board with its button")
    cycle = getattr(handle, "power_cycle", None)
    if cycle is None:
        raise HTTPException(409, "this emulator cannot be power-cycled")
    await controller.power_cycle(cycle)
    return {"power_cycled": True, "mode": controller.mode.value,
            "emergency": controller.emergency_state(), "warnings": controller.warnings()}
