"""Endpoints that move the robot or change its mode: mode, emergency, velocity."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter
from fastapi.exceptions import RequestValidationError

from protocol import ModeChangeConfig, ModeChangeRun, Result

from ..command import REST
from ..deps import AppSettings, Controller, ok_or_raise, result_body
from ..schemas import (
    Command,
    EmergencyRequest,
    ModeAnswer,
    ModeRequest,
    VelocityAnswer,
    VelocityRequest,
)

router = APIRouter(prefix="/api", tags=["control"])
REFUSED: dict[int | str, dict[str, Any]] = {
    409: {"description": "refused (by the firmware, or by the server before the wire)"},
    503: {"description": "robot link down"},
    504: {"description": "no answer"},
}


@router.post("/mode", responses=REFUSED, response_model_exclude_none=True)
async def set_mode(body: ModeRequest, controller: Controller) -> ModeAnswer:
    """ModeChange_Run (followed by SetVelocity(0, 0)) or ModeChange_Config.

    Asking for the mode already in force succeeds at once and sends nothing (`note` says so).
    """
    if controller.link.connected and controller.mode.value == body.mode:
        return ModeAnswer(result=Result.Ok.name, code=int(Result.Ok),
                          note=f"already in {body.mode} mode; nothing sent")
    request = ModeChangeRun() if body.mode == "run" else ModeChangeConfig()
    answer = ok_or_raise(await controller.request(request))
    return ModeAnswer(**result_body(answer))  # type: ignore[arg-type]


@router.post("/emergency", responses=REFUSED)
async def emergency(body: EmergencyRequest, controller: Controller) -> dict[str, Any]:
    """Latch the e-stop (goes out ahead of everything) or release it (zeroes the setpoint).

    Latching always latches the server (even with the link down: it is sent on reconnect);
    releasing needs the link. A release the firmware answers NotAvailable to (it was not in
    Emergency) still releases the latch. `emergency.source`: `page:<client>` (a dashboard),
    `api` (a REST client), `firmware` (the board's watchdog or button), or null.
    """
    source = f"page:{body.client}" if body.client else "api"
    answer = await controller.emergency(body.active, source)
    return {**result_body(answer), "emergency": controller.emergency_state()}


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
    return VelocityAnswer(
        **result_body(answer),  # type: ignore[arg-type]
        command=Command(linear=wire.linear, angular=wire.angular, source=wire.source),
        driving=controller.arbiter.output_source == REST,
    )
