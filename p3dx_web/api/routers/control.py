"""Endpoints that move the robot or change its mode: mode, emergency, velocity."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

from p3dx_web.api.deps import AppSettings, Controller, ok_or_raise, result_body
from p3dx_web.control import actions
from p3dx_web.control.arbiter import REST
from p3dx_web.control.controller import ResetNeeded
from p3dx_web.core.schemas import (
    Command,
    EmergencyRequest,
    ModeAnswer,
    ModeRequest,
    VelocityAnswer,
    VelocityRequest,
)
from protocol import Result

router = APIRouter(prefix="/api", tags=["control"])
REFUSED: dict[int | str, dict[str, Any]] = {
    409: {"description": "refused (by the firmware, or by the server before the wire)"},
    503: {"description": "robot link down"},
    504: {"description": "no answer"},
}


@router.post("/mode", responses=REFUSED, response_model_exclude_none=True)
async def set_mode(body: ModeRequest, controller: Controller,
                   settings: AppSettings) -> ModeAnswer:
    """ModeChange_Run (followed by SetVelocity(0, 0)) or ModeChange_Config.

    Asking for the mode already in force succeeds at once and sends nothing (`note` says so).
    With the stock firmware (`--firmware stock`, the default) Run → Config is refused with
    409 before the wire: the board cannot leave Run without a reset (firmware.md, item 1).
    """
    answer = await actions.change_mode(controller, body.mode)
    if answer is None:
        return ModeAnswer(result=Result.Ok.name, code=int(Result.Ok),
                          note=actions.already(body.mode))
    hazard = controller.model.hazard
    answer = ok_or_raise(answer, hazard.message if hazard is not None else None)
    return ModeAnswer(**result_body(answer))  # type: ignore[arg-type]


@router.post("/emergency", responses=REFUSED, response_model=dict[str, Any])
async def emergency(body: EmergencyRequest, controller: Controller) -> Any:
    """Latch the e-stop (goes out ahead of everything) or release it (zeroes the setpoint).

    Latching always latches the server and answers 200: with the link down, `sent` is false,
    the result null, and Emergency_Begin goes out first when the link returns. Releasing needs
    the link. A release the firmware answers NotAvailable to (it was not in Emergency) still
    releases the latch; one that takes a board that left Run by itself back to Config is
    stopped again (409, `detail` says why, `board_reset_needed` true); after that, a release
    is refused before the wire (409, `sent` false) unless `board_reset` says the board was
    reset since. `emergency.source`: `page:<client>` (a dashboard),
    `api` (a REST client), `firmware` (the board's watchdog or button), or null.
    """
    source = f"page:{body.client}" if body.client else "api"
    try:
        answer = await controller.emergency(body.active, source, board_reset=body.board_reset)
    except ResetNeeded as exc:  # nothing sent: Emergency_End would restart it in Config
        return JSONResponse({"result": Result.Error_Command_NotAvailable.name,
                             "code": int(Result.Error_Command_NotAvailable), "sent": False,
                             "detail": str(exc), "board_reset_needed": True,
                             "emergency": controller.emergency_state()}, status_code=409)
    if answer is None:
        return {"result": None, "code": None, "sent": False, "emergency":
                controller.emergency_state(), "detail": (
                    "the link is down: the e-stop is latched on the server, and Emergency_Begin "
                    "goes out first when the link returns")}
    out: dict[str, Any] = {**result_body(answer), "sent": True,
                           "emergency": controller.emergency_state()}
    again = actions.stopped_again(controller, body.active)
    if again is not None:  # the release took it somewhere unsafe: stopped again
        out["detail"] = again
        out["board_reset_needed"] = actions.needs_board_reset(controller)
        return JSONResponse(out, status_code=409)
    return out


@router.post("/velocity", responses=REFUSED)
async def velocity(
    body: VelocityRequest, controller: Controller, settings: AppSettings
) -> VelocityAnswer:
    """Command a body velocity, held for the command timeout (renew it faster than that).

    Beyond the server's limits → 422; outside Run or with the e-stop latched → 409 and
    nothing is sent. A higher-priority source (teleop) may be driving instead (`driving`).
    """
    errors = [
        {"type": "less_than_equal", "loc": ("body", name), "input": value,
         "ctx": {"le": limit},
         "msg": f"|{name}| must be at most {limit} {unit} (the server's limit, --max-{name})"}
        for name, value, limit, unit in (
            ("linear", body.linear, settings.max_linear, "m/s"),
            ("angular", body.angular, settings.max_angular, "rad/s"))
        if abs(value) > limit
    ]
    if errors:
        raise RequestValidationError(errors)
    answer = ok_or_raise(await controller.command(REST, body.linear, body.angular))
    wire = controller.wire_command
    model = controller.model
    return VelocityAnswer(
        **result_body(answer),  # type: ignore[arg-type]
        command=Command(linear=wire.linear, angular=wire.angular, source=wire.source),
        driving=controller.arbiter.output_source == REST and model.wheels.follow is not False,
        configured=model.config.configured,
        warning=model.drive_warning(),
    )
