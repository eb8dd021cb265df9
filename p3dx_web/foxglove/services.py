"""Foxglove services (e-stop, Run, Config) and the configuration as parameters.

Services take and answer JSON in the shape of std_srvs' SetBool and Trigger
(`{"data": bool}` → `{"success", "message"}`). Parameters are named `p3dx.<kind>.<field>`
(`p3dx.robot.baseline`, `p3dx.pid.left.proportional`, `p3dx.led.voltage_red`, …) in SI
units; a set validates the whole configuration it belongs to and sends it like
`PUT /api/config/<kind>`: refused input or a firmware refusal changes nothing and is named.
"""

from __future__ import annotations

import json
from typing import TYPE_CHECKING, Any

from pydantic import ValidationError

from p3dx_web.control import actions
from p3dx_web.control.controller import CommandRefused
from p3dx_web.core.schemas import LedConfig, PidConfig, RobotConfig
from p3dx_web.foxglove import wsproto
from p3dx_web.link.robot_link import LinkError
from protocol import Response, Result, result_name

if TYPE_CHECKING:
    from p3dx_web.control.controller import RobotController
    from p3dx_web.foxglove.session import FoxgloveSession

NO_CONTROL = ("control from Foxglove is off for this connection: start the server with "
              "--foxglove-control, connect from an allowed origin, and give the token if one "
              "is set")
SOURCE = "foxglove"
PREFIX = "p3dx."
MODELS: dict[str, type[RobotConfig] | type[PidConfig] | type[LedConfig]] = {
    "robot": RobotConfig, "pid": PidConfig, "led": LedConfig}
_SET_BOOL = {"type": "object", "properties": {"data": {"type": "boolean"}}, "required": ["data"]}
_TRIGGER: dict[str, Any] = {"type": "object", "properties": {}}
_ANSWER = {"type": "object", "properties": {"success": {"type": "boolean"},
                                            "message": {"type": "string"}}}
SERVICES: list[dict[str, Any]] = [
    {"id": 1, "name": "/p3dx/emergency_stop", "type": "std_srvs/srv/SetBool", "schema": _SET_BOOL,
     "doc": "data true latches the e-stop, false releases it"},
    {"id": 2, "name": "/p3dx/run", "type": "std_srvs/srv/Trigger", "schema": _TRIGGER,
     "doc": "ModeChange_Run (zero follows)"},
    {"id": 3, "name": "/p3dx/config", "type": "std_srvs/srv/Trigger", "schema": _TRIGGER,
     "doc": "ModeChange_Config (refused in Run on the stock firmware)"},
]


def advertise_services() -> str:
    """The advertiseServices message (JSON request and response schemas)."""
    entries = []
    for service in SERVICES:
        request = json.dumps(service["schema"])
        entries.append({
            "id": service["id"], "name": service["name"], "type": service["type"],
            "requestSchema": request, "responseSchema": json.dumps(_ANSWER),
            "request": {"encoding": "json", "schemaName": f"{service['type']}_Request",
                        "schemaEncoding": "jsonschema", "schema": request},
            "response": {"encoding": "json", "schemaName": f"{service['type']}_Response",
                         "schemaEncoding": "jsonschema", "schema": json.dumps(_ANSWER)},
        })
    return wsproto.text("advertiseServices", services=entries)


async def call(session: FoxgloveSession, call: wsproto.ServiceCall) -> str | bytes:
    """Run one service call; the response (binary) or a serviceCallFailure (JSON)."""
    def failure(message: str) -> str:
        return wsproto.text("serviceCallFailure", serviceId=call.service_id,
                            callId=call.call_id, message=message)

    if not session.may_control:
        return failure(NO_CONTROL)
    if call.encoding != "json":
        return failure("services take JSON")
    try:
        request = json.loads(call.payload or b"{}")
    except ValueError:
        return failure("the request is not JSON")
    if not isinstance(request, dict):
        return failure("the request is a JSON object")
    controller = session.hub.controller
    try:
        if call.service_id == 1:
            active = request.get("data")
            if not isinstance(active, bool):
                return failure('e-stop takes {"data": true | false}')
            answer = await controller.emergency(active, SOURCE)
            again = actions.stopped_again(controller, active)
            if again is not None:  # as REST answers it: not a success
                return _respond(call, False, again)
        elif call.service_id in (2, 3):
            mode = "run" if call.service_id == 2 else "config"
            answer = await actions.change_mode(controller, mode)
        else:
            return failure(f"no service with id {call.service_id}")
    except (CommandRefused, LinkError) as exc:
        return _respond(call, False, str(exc))
    return _respond(call, *_outcome(answer))


def _outcome(answer: Response | None) -> tuple[bool, str]:
    if answer is None:  # an e-stop latched while the link is down, or the mode already in force
        return True, "nothing sent: latched on the server (sent first when the link returns), " \
                     "or the board is already in that mode"
    name = result_name(int(answer.result))
    return answer.result == Result.Ok, name


def _respond(call: wsproto.ServiceCall, success: bool, message: str) -> bytes:
    payload = json.dumps({"success": success, "message": message}).encode()
    return wsproto.service_call_response(call.service_id, call.call_id, "json", payload)


def current_parameters(controller: RobotController) -> dict[str, Any]:
    """Every parameter by name, from the configuration the firmware last accepted."""
    found: dict[str, Any] = {}
    for kind, model in MODELS.items():
        values = model.of(getattr(controller.config, kind)).model_dump()
        _flatten(f"{PREFIX}{kind}", values, found)
    return found


def _flatten(prefix: str, values: dict[str, Any], into: dict[str, Any]) -> None:
    for key, value in values.items():
        if isinstance(value, dict):
            _flatten(f"{prefix}.{key}", value, into)
        else:
            into[f"{prefix}.{key}"] = value


def parameter_values(controller: RobotController, names: list[Any], request_id: Any) -> str:
    """The parameterValues message for names (all when empty)."""
    current = current_parameters(controller)
    wanted = [n for n in names if isinstance(n, str)] or list(current)
    parameters = [{"name": n, "value": current[n],
                   **({"type": "float64"} if isinstance(current[n], float) else {})}
                  for n in wanted if n in current]
    fields: dict[str, Any] = {"parameters": parameters}
    if isinstance(request_id, str):
        fields["id"] = request_id
    return wsproto.text("parameterValues", **fields)


async def set_parameters(controller: RobotController, parameters: Any) -> list[tuple[int, str]]:
    """Apply a setParameters request, one configuration at a time; status lines to send."""
    if not isinstance(parameters, list):
        return [(wsproto.ERROR, "setParameters needs a list of parameters")]
    current = current_parameters(controller)
    changes: dict[str, dict[str, Any]] = {}
    statuses: list[tuple[int, str]] = []
    for entry in parameters:
        name = entry.get("name") if isinstance(entry, dict) else None
        if name not in current:
            statuses.append((wsproto.ERROR, f"no parameter {name!r}"))
            continue
        kind = name[len(PREFIX):].split(".", 1)[0]
        changes.setdefault(kind, {})[name] = entry.get("value")
    for kind, changed in changes.items():
        statuses.append(await _apply(controller, kind, {**current, **changed}))
    return statuses


async def _apply(controller: RobotController, kind: str, values: dict[str, Any]) -> tuple[int, str]:
    nested: dict[str, Any] = {}
    for name, value in values.items():
        parts = name[len(PREFIX):].split(".")
        if parts[0] != kind:
            continue
        target = nested
        for part in parts[1:-1]:
            target = target.setdefault(part, {})
        target[parts[-1]] = value
    try:
        body = MODELS[kind].model_validate(nested)
    except ValidationError as exc:
        problems = "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors())
        return wsproto.ERROR, f"{kind} configuration refused, nothing sent: {problems}"
    try:
        answer = await controller.request(body.to_message())
    except LinkError as exc:
        return wsproto.ERROR, f"{kind} configuration not sent: {exc}"
    if answer.result != Result.Ok:
        return wsproto.ERROR, (f"{kind} configuration refused by the firmware: "
                               f"{result_name(int(answer.result))}")
    return wsproto.INFO, f"{kind} configuration accepted"
