"""FastAPI dependencies as named `Annotated` aliases, and firmware answers → HTTP errors."""

from __future__ import annotations

import json
import logging
import math
from typing import Annotated, Any

from fastapi import Depends, Request
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

from p3dx_web.control.controller import CommandRefused, RobotController
from p3dx_web.core.logs import RepeatLimiter
from p3dx_web.core.settings import Settings
from p3dx_web.link.robot_link import LinkClosed, LinkTimeout
from protocol import Response, Result
from protocol import result_name as protocol_result_name

_refusals = RepeatLimiter(logging.getLogger("p3dx_web.api"))


class FirmwareRefused(Exception):
    """The firmware answered something other than Ok (→ 409 with its result, and detail)."""

    def __init__(self, answer: Response, detail: str | None = None) -> None:
        super().__init__(result_name(answer))
        self.answer = answer
        self.detail = detail


def result_name(answer: Response) -> str:
    """The firmware's name of the answer's result code."""
    return protocol_result_name(int(answer.result))


def result_body(answer: Response) -> dict[str, str | int]:
    """`{"result": name, "code": id}`."""
    return {"result": result_name(answer), "code": int(answer.result)}


def ok_or_raise(answer: Response, detail: str | None = None) -> Response:
    """Return answer if the firmware said Ok, else raise FirmwareRefused (with detail)."""
    if answer.result != Result.Ok:
        raise FirmwareRefused(answer, detail)
    return answer


def get_controller(request: Request) -> RobotController:
    """The app's robot controller (made in the lifespan)."""
    controller: RobotController = request.app.state.controller
    return controller


def get_settings(request: Request) -> Settings:
    """The app's settings."""
    settings: Settings = request.app.state.settings
    return settings


Controller = Annotated[RobotController, Depends(get_controller)]
AppSettings = Annotated[Settings, Depends(get_settings)]


async def on_firmware_refused(_: Request, exc: Exception) -> JSONResponse:
    """409 with the firmware's result."""
    assert isinstance(exc, FirmwareRefused)
    body: dict[str, Any] = result_body(exc.answer)
    if exc.detail:
        body["detail"] = exc.detail
    _refusals.log(logging.INFO, f"fw:{body['result']}", "the firmware refused a request: %s",
                  body["result"])
    return JSONResponse(body, status_code=409)


async def on_command_refused(_: Request, exc: Exception) -> JSONResponse:
    """409: the server refused before the wire (nothing was sent)."""
    body = {"result": Result.Error_Command_NotAvailable.name,
            "code": int(Result.Error_Command_NotAvailable), "detail": str(exc), "sent": False,
            "reason": getattr(exc, "code", "refused")}
    _refusals.log(logging.INFO, f"server:{exc}", "refused before the wire: %s", exc)
    return JSONResponse(body, status_code=409)


async def on_link_closed(_: Request, exc: Exception) -> JSONResponse:
    """503: the serial link is down."""
    return JSONResponse({"detail": f"robot link down: {exc}"}, status_code=503)


async def on_link_timeout(_: Request, exc: Exception) -> JSONResponse:
    """504: the board did not answer."""
    return JSONResponse({"detail": f"robot did not answer: {exc}"}, status_code=504)


def _json_safe(value: Any) -> Any:
    """value with non-finite floats written as strings (NaN is not JSON)."""
    if isinstance(value, float) and not math.isfinite(value):
        return repr(value)
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    return value


NOT_AN_OBJECT = frozenset({"model_attributes_type", "model_type", "dict_type"})


def _body_hint(request: Request, error: dict[str, Any]) -> dict[str, Any]:
    """error, with a plain message when the body as a whole is missing or not a JSON object
    (pydantic's says "a valid dictionary or object to extract fields from")."""
    if tuple(error.get("loc", ())) != ("body",):
        return error
    media = request.headers.get("content-type", "").split(";")[0].strip().lower()
    if error.get("type") == "missing":
        return {**error, "msg": "a JSON object body is expected, and none was sent"}
    if error.get("type") not in NOT_AN_OBJECT:
        return error
    if media != "application/json":
        sent = f"Content-Type {media}" if media else "no Content-Type"
        return {**error, "msg": f"a JSON body is expected (Content-Type: application/json); "
                                f"this request has {sent}"}
    return {**error, "msg": "the body must be a JSON object ({...})"}


async def on_validation_error(request: Request, exc: Exception) -> JSONResponse:
    """422 listing what is wrong, even when the bad input was NaN or infinity."""
    assert isinstance(exc, RequestValidationError)
    errors = [_body_hint(request, dict(error)) for error in exc.errors()]
    detail = _json_safe(jsonable_encoder(errors, custom_encoder={Exception: str}))
    json.dumps(detail, allow_nan=False)
    return JSONResponse({"detail": detail}, status_code=422)


EXCEPTION_HANDLERS = {
    RequestValidationError: on_validation_error,
    FirmwareRefused: on_firmware_refused,
    CommandRefused: on_command_refused,
    LinkClosed: on_link_closed,
    LinkTimeout: on_link_timeout,
}
