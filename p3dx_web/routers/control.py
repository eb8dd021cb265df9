"""Endpoints that move the robot or change its mode: mode, emergency, velocity."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

from protocol import ModeChangeConfig, ModeChangeRun

from ..command import REST
from ..deps import AppSettings, Controller, ok_or_raise, result_body
from ..firmware_guard import mode_change_refusal
from ..robot import CommandRefused
from ..schemas import (
    Command,
    EmergencyRequest,
    ModeRequest,
    ResultBody,
    VelocityAnswer,
    VelocityRequest,
)

router = APIRouter(prefix="/api", tags=["control"])
REFUSED: dict[int | str, dict[str, Any]] = {
    409: {"description": "refused (by the firmware, or by the server before the wire)"},
    503: {"description": "robot link down"},
    504: {"description": "no answer"},
}


@router.post("/mode", responses=REFUSED)
async def set_mode(body: ModeRequest, controller: Controller,
                   settings: AppSettings) -> ResultBody:
    """ModeChange_Run (followed by SetVelocity(0, 0)) or ModeChange_Config.

    With the stock firmware (`--firmware stock`, the default) Run → Config is refused with
    409 before the wire: the board cannot leave Run without a reset (firmware.md, item 1).
    """
    if controller.link.connected:
        refusal = mode_change_refusal(settings.firmware, body.mode, controller.mode)
        if refusal is not None:
            raise CommandRefused(refusal)
    request = ModeChangeRun() if body.mode == "run" else ModeChangeConfig()
    answer = await controller.request(request)
    answer = ok_or_raise(answer, controller.health.needs_reset)
    return ResultBody(**result_body(answer))  # type: ignore[arg-type]


@router.post("/emergency", responses=REFUSED, response_model=dict[str, Any])
async def emergency(body: EmergencyRequest, controller: Controller) -> Any:
    """Latch the e-stop (goes out ahead of everything) or release it (zeroes the setpoint).

    Latching always latches the server and answers 200: with the link down, `sent` is false,
    the result null, and Emergency_Begin goes out first when the link returns. Releasing needs
    the link. A release the firmware answers NotAvailable to (it was not in Emergency) still
    releases the latch.
    """
    answer = await controller.emergency(body.active, "api")
    if answer is None:
        return {"result": None, "code": None, "sent": False, "emergency":
                controller.emergency_state(), "detail": (
                    "the link is down: the e-stop is latched on the server, and Emergency_Begin "
                    "goes out first when the link returns")}
    out: dict[str, Any] = {**result_body(answer), "sent": True,
                           "emergency": controller.emergency_state()}
    if not body.active and controller.arbiter.latched:  # latched again before it was done
        out["detail"] = controller.health.needs_reset or "latched again meanwhile"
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
    errors = []
    if abs(body.linear) > settings.max_linear:
        errors.append(("linear", settings.max_linear))
    if abs(body.angular) > settings.max_angular:
        errors.append(("angular", settings.max_angular))
    if errors:
        raise RequestValidationError(
            [{"type": "less_than_equal", "loc": ("body", name), "input": getattr(body, name),
              "msg": f"|{name}| must be at most the server limit {limit}"}
             for name, limit in errors]
        )
    answer = ok_or_raise(await controller.command(REST, body.linear, body.angular))
    wire = controller.wire_command
    warning = controller.health.warning
    return VelocityAnswer(
        **result_body(answer),  # type: ignore[arg-type]
        command=Command(linear=wire.linear, angular=wire.angular, source=wire.source),
        driving=controller.arbiter.output_source == REST,
        configured=controller.health.configured,
        warning=warning,
    )
