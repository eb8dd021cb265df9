"""schemathesis against the server's own OpenAPI document, with the emulator behind it.

Every operation gets up to `MAX_EXAMPLES` schema-valid and as many schema-invalid cases; each is
sent to a live server and checked by schemathesis' default checks (no 5xx at all, status
codes, headers and bodies as the schema says). The robot is put in Run first so odometry
exists; the cases then move it between modes and e-stop as they like.
"""

from __future__ import annotations

from typing import Any

import httpx
import schemathesis
from hypothesis import HealthCheck, given, settings
from hypothesis.errors import Unsatisfiable
from schemathesis.generation.modes import GenerationMode
from schemathesis.specs.openapi.checks import (
    positive_data_acceptance,
    status_code_conformance,
)

from emulator.transport import EmulatorHandle
from tests.web.conftest import live_server, server_settings, wait_for

MAX_EXAMPLES = 30
RUNTIME_LIMITS = {"/api/velocity", "/api/motion"}
"""The schema documents the hardware's bounds (±1.2 m/s, ±5.2 rad/s); the server's own limits
are settings (0.75, 2.0 by default) refused with 422, so a schema-valid velocity (or a motion's
`max_linear`/`max_angular`, or a path over 100 m long) beyond them is rightly refused:
positive-data acceptance is not checked there (everything else is)."""
CROSS_FIELD = {"/api/config/led"}
"""Rules between fields JSON Schema cannot say (the LED's red threshold below its orange one,
refused with a 422 naming both): positive-data acceptance is not checked there either."""
UNPARSABLE_BODY = 400
"""FastAPI answers a body that is not JSON at all with 400, which the routes do not document;
for schema-invalid cases the status is checked here instead (a 4xx the API uses, never 5xx)."""


def check_operation(operation: Any, base_url: str, mode: GenerationMode) -> int:
    """Run the generated cases of one operation; return how many were sent."""
    sent = []

    excluded = ([positive_data_acceptance] if operation.path in RUNTIME_LIMITS | CROSS_FIELD
                else [])
    if mode is GenerationMode.NEGATIVE:
        excluded.append(status_code_conformance)  # see UNPARSABLE_BODY

    @given(case=operation.as_strategy(generation_mode=mode))
    @settings(max_examples=MAX_EXAMPLES, deadline=None, database=None,
              suppress_health_check=list(HealthCheck))
    def check(case: Any) -> None:
        response = case.call_and_validate(base_url=base_url, excluded_checks=excluded)
        if mode is GenerationMode.NEGATIVE:
            assert response.status_code in (200, 400, 404, 405, 409, 422), response.text
        sent.append(response.status_code)

    try:
        check()
    except Unsatisfiable:  # nothing to get wrong (a GET without parameters): no negative case
        assert mode is GenerationMode.NEGATIVE
    return len(sent)


def test_every_operation_conforms_to_the_schema_and_never_fails(
    pty_board: EmulatorHandle,
) -> None:
    with live_server(server_settings(pty_board)) as url:
        wait_for(lambda: httpx.get(url + "/api/state").json()["mode"] == "config", what="up")
        assert httpx.post(url + "/api/mode", json={"mode": "run"}).status_code == 200
        wait_for(lambda: httpx.get(url + "/api/odometry").status_code == 200, what="odometry")
        schema = schemathesis.openapi.from_url(url + "/openapi.json")
        operations = [result.ok() for result in schema.get_all_operations()]
        counts = {f"{mode.value} {op.method.upper()} {op.path}": check_operation(op, url, mode)
                  for mode in (GenerationMode.POSITIVE, GenerationMode.NEGATIVE)
                  for op in operations}
        alive = httpx.get(url + "/api/health").json()
    print("\n" + ", ".join(f"{name}: {n}" for name, n in counts.items()))
    assert len(counts) >= 16
    assert all(n > 0 for name, n in counts.items() if name.startswith("positive"))
    assert sum(n for name, n in counts.items() if name.startswith("negative")) > 50
    assert alive["status"] == "ok" and alive["link_connected"] is True
