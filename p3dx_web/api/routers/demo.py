"""Demo-only endpoints: power-cycle the emulated board (the real robot's reset button) and
work its other inputs (the user and motors buttons, a UART error, the battery).

The board runs in a process of its own (`p3dx_web.demo`); both reach it over its side
channel. A board whose process is not running answers 503, at once.
"""

from __future__ import annotations

from typing import Any, Literal

from fastapi import APIRouter, HTTPException, Request
from fastapi.concurrency import run_in_threadpool
from pydantic import Field

from emulator import controls
from p3dx_web.api.deps import AppSettings, Controller
from p3dx_web.core.schemas import Strict
from p3dx_web.demo.board import BoardGone, BoardRefused, DemoBoard

router = APIRouter(prefix="/api/demo", tags=["demo"])
GONE = ("the demo board's process is not running (like an unplugged board): restart the "
        "server")


def _board(request: Request, settings: AppSettings, instead: str) -> DemoBoard:
    """The demo's board, or 404 outside the demo (saying what to do instead), or 503."""
    board: DemoBoard | None = getattr(request.app.state, "demo", None)
    if not settings.demo or board is None:
        raise HTTPException(404, f"only in demo mode (--demo): {instead}")
    if not board.alive:
        raise HTTPException(503, GONE)
    return board


@router.post("/power-cycle", responses={404: {"description": "not in demo mode"},
                                        409: {"description": "the emulator cannot do it"},
                                        503: {"description": "robot link down, or the demo "
                                                           "board's process not running"}})
async def power_cycle(request: Request, controller: Controller,
                      settings: AppSettings) -> dict[str, Any]:
    """Reset the emulated board (power-up state: Config, default gains, motors off); the
    server then re-learns the mode and pushes the profile. Nothing moves because of it."""
    board = _board(request, settings, "reset a real board with its button")
    try:
        await controller.power_cycle(board.power_cycle)
    except BoardGone:
        raise HTTPException(503, GONE) from None
    except BoardRefused as exc:
        raise HTTPException(409, str(exc)) from None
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
                                  503: {"description": "the demo board's process not running"}})
async def board(body: BoardRequest, request: Request, settings: AppSettings) -> dict[str, Any]:
    """Work the emulated board's inputs: the user button (down, up, a short or a long
    press timed on the board's clock), the motors button, a UART error, the battery voltage;
    `dump` only reads. Answers the board's state afterwards (what it never sends over the
    wire). There is no fault-pin action: this firmware has no interrupt on those pins."""
    demo_board = _board(request, settings, "a real board's buttons are on the board")
    try:
        action = controls.BoardAction(body.action, uart_error=body.uart_error, volts=body.volts)
        controls.check(action, demo_board.config)
    except ValueError as exc:
        raise HTTPException(422, str(exc)) from None
    try:
        await run_in_threadpool(demo_board.control, action)
        state = await run_in_threadpool(demo_board.control, controls.BoardAction("dump"))
    except BoardGone:
        raise HTTPException(503, GONE) from None
    except BoardRefused as exc:
        raise HTTPException(409, str(exc)) from None
    except RuntimeError as exc:  # the emulator's thread is gone or did not answer
        raise HTTPException(503, str(exc)) from None
    return {"action": body.action, "board": state}
