"""Demo-only endpoints: power-cycle the emulated board (the real robot's reset button) and
work its other inputs (the user and motors buttons, a UART error, the battery)."""

from __future__ import annotations

from typing import Any, Literal

from fastapi import APIRouter, HTTPException, Request
from fastapi.concurrency import run_in_threadpool
from pydantic import Field

from emulator import controls
from p3dx_web.api.deps import AppSettings, Controller
from p3dx_web.core.schemas import Strict

router = APIRouter(prefix="/api/demo", tags=["demo"])

def _emulator(request: Request, settings: AppSettings, instead: str) -> Any:
    """The demo's emulator handle, or 404 outside the demo (saying what to do instead)."""
    handle = getattr(request.app.state, "emulator", None)
    if not settings.demo or handle is None:
        raise HTTPException(404, f"only in demo mode (--demo): {instead}")
    return handle


@router.post("/power-cycle", responses={404: {"description": "not in demo mode"},
                                        409: {"description": "the emulator cannot do it"},
                                        503: {"description": "robot link down"}})
async def power_cycle(request: Request, controller: Controller,
                      settings: AppSettings) -> dict[str, Any]:
    """Reset the emulated board (power-up state: Config, default gains, motors off); the
    server then re-learns the mode and pushes the profile. Nothing moves because of it."""
    handle = _emulator(request, settings, "reset a real board with its button")
    cycle = getattr(handle, "power_cycle", None)
    if cycle is None:
        raise HTTPException(409, "this emulator cannot be power-cycled")
    await controller.power_cycle(cycle)
    return {"power_cycled": True, "mode": controller.mode.value,
            "emergency": controller.emergency_state(), "warnings": controller.warnings()}


class BoardRequest(Strict):
    """One of the board's inputs, as `p3dx-emulator --control` takes them."""

    action: Literal["user-press", "user-release", "user-short", "user-long", "motors-press",
                    "motors-release", "motors-click", "uart-error", "battery", "dump"]
    uart_error: Literal["pe", "ne", "fe", "ore", "rto"] | None = Field(
        None, description="with uart-error: parity, noise, frame, overrun, receiver timeout")
    volts: float | None = Field(None, description="with battery: open-circuit voltage (V)")


@router.post("/board", responses={404: {"description": "not in demo mode"},
                                  409: {"description": "the board's state refuses it "
                                                       "(a button already down or up)"},
                                  422: {"description": "not a board input"},
                                  503: {"description": "the emulator did not answer"}})
async def board(body: BoardRequest, request: Request, settings: AppSettings) -> dict[str, Any]:
    """Work the emulated board's inputs: the user button (down, up, a short or a long
    press timed on the board's clock), the motors button, a UART error, the battery voltage;
    `dump` only reads. Answers the board's state afterwards (what it never sends over the
    wire). There is no fault-pin action: this firmware has no interrupt on those pins."""
    handle = _emulator(request, settings, "a real board's buttons are on the board")
    try:
        action = controls.BoardAction(body.action, uart_error=body.uart_error, volts=body.volts)
        controls.check(action, handle.emulator.config)
    except ValueError as exc:
        raise HTTPException(422, str(exc)) from None
    try:
        await run_in_threadpool(handle.control, action)
        state = await run_in_threadpool(handle.control, controls.BoardAction("dump"))
    except ValueError as exc:
        raise HTTPException(409, str(exc)) from None
    except RuntimeError as exc:  # the emulator's thread is gone or did not answer
        raise HTTPException(503, str(exc)) from None
    return {"action": body.action, "board": state}
