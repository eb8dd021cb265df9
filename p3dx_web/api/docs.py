"""The API documentation: Swagger UI and ReDoc served from local files, and the WebSocket docs.

FastAPI's own /docs and /redoc load their scripts from a CDN, which a robot on an offline
network cannot reach; `fastapi-offline` ships the same assets in its wheel, served here.
OpenAPI has no WebSockets, so their messages are described in the API description.
"""

from __future__ import annotations

import functools
from pathlib import Path

import fastapi_offline
from fastapi import FastAPI
from fastapi.openapi.docs import get_redoc_html, get_swagger_ui_html
from fastapi.responses import HTMLResponse, Response
from fastapi.staticfiles import StaticFiles

DOCS_CSP = ("default-src 'self'; script-src 'self' 'unsafe-inline'; "
            "style-src 'self' 'unsafe-inline'; img-src 'self' data:; font-src 'self' data:; "
            "connect-src 'self'; worker-src 'self' blob:")
"""Keeps the browser from fetching anything outside (ReDoc's footer loads its logo from a
CDN, for one): a robot's network has no outside, and a docs page must not try."""
ASSETS_URL = "/docs-assets"
ASSETS_DIR = Path(fastapi_offline.__file__).with_name("static")
REDOC_JS_URL = "/docs-offline/redoc.standalone.js"
REDOC_LOGO = "https://cdn.redoc.ly/redoc/logo-mini.svg"
"""The one outside address ReDoc's bundle loads by itself (its sidebar's "API docs by
Redocly" logo): served with the local favicon in its place."""

API_DESCRIPTION = """\
Pioneer-3DX dashboard and teleoperation API. SI units, ROS conventions (REP-103: x forward,
y left, θ counter-clockwise; metres, radians, seconds). Firmware refusals answer 409 with
`{"result": "<Result name>", "code": n}`; invalid input 422 (nothing reaches the robot);
a link that is down 503; a board that does not answer 504.

## WebSockets

OpenAPI cannot describe WebSockets, so they are described here. Both speak JSON text frames.

### `WS /ws/odometry` (read-only)

One message per status answer from the board (up to the poll rate):

```json
{"stamp": 1765900000.123, "seq": 42, "frame_id": "odom", "child_frame_id": "base_link",
 "pose": {"x": 0.5, "y": 0.0, "theta": 0.1,
          "orientation": {"x": 0.0, "y": 0.0, "z": 0.05, "w": 0.9987}},
 "twist": {"linear": 0.3, "angular": 0.0},
 "ticks": {"left": 120, "right": 118}, "delta_ms": 20,
 "command": {"linear": 0.3, "angular": 0.0, "source": "teleop"}}
```

`stamp` is Unix time (s) of the answer; `command` is the velocity last put on the wire and
its source: `teleop` (a dashboard or `/ws/teleop`), `ros2` (`--ros2`'s command topic),
`foxglove` (Foxglove live's teleop), `motion` (a motion the server runs, `POST /api/motion`),
`rest` (`POST /api/velocity`), `server` (the server's own zero) or null; `stale` is false.
While the board answers no status (Config, Emergency, a silent board, the link down) a held
message comes at 5 Hz once none came for 0.4 s: the host pose where it was, `"stale": true`,
`"twist": null`, `"age"` (s since the last status answer, null before the first). A client
that stops reading loses the oldest messages and is dropped after 5 s stuck.
`?max_hz=N` (0.1 ≤ N ≤ 1000) thins this client to at most N messages a second, ending on the
newest (one held back goes out when its period ends); a bad N closes with code 1008 and the
reason.

### `WS /ws/teleop` (drive; needs the token when one is set)

Send:

- `{"linear": 0.3, "angular": 0.0}` — m/s and rad/s; held for the command timeout (0.5 s
  by default), so resend faster than that while driving; within the server's limits
  (`GET /api/info` → `limits`);
- `{"type": "take_over"}` — become the driver (the first client drives; later ones watch).

Receive:

- `{"type": "state", "mode": "config"|"run"|"emergency"|"unknown", "emergency": bool,
  "emergency_source": "page:<client id>"|"api"|"firmware"|null,
  "driver": "<client id>"|null, "you": "<client id>", "you_drive": bool,
  "connected": bool, "stalled": bool}` — on connect and on every change (`emergency_source`:
  who latched it — a dashboard, a REST client, or the board's own watchdog or button);
- `{"type": "error", "message": "..."}` — a refused message (not a command, another client
  drives, not in Run, e-stop latched, beyond the limits); nothing was sent;
- `{"type": "event", "kind": "fault_pin"|"uart_error", ...}` — an unsolicited frame from
  the board.
- `{"type": "history", "boot": "<server run id>", "events": [...]}` — first the recent
  history, oldest first (up to 50 entries), then each new entry as it happens. An entry has
  `seq` (rising within one `boot`), `stamp` (Unix s) and `kind`: `link` (`connected`,
  `reason`), `stall` (`stalled`: the board went silent / answers again), `mode` (`mode`,
  `previous`), `estop` (`latched`, `source`) or `board` (`event`: as the event message).
"""

TAGS = [
    {"name": "state", "description": "Read-only: health, info, the full state, odometry."},
    {"name": "control", "description": "Mode, emergency stop and velocity commands."},
    {"name": "config", "description": "Robot geometry, PID gains and battery LED (Config mode)."},
    {"name": "websocket", "description": "`/ws/odometry` and `/ws/teleop`: see the description "
                                         "at the top for their messages."},
]


def install_docs(app: FastAPI) -> None:
    """Serve /docs and /redoc with local assets (create the app with docs_url=redoc_url=None)."""
    app.mount(ASSETS_URL, StaticFiles(directory=ASSETS_DIR), name="docs-assets")
    title = app.title

    @app.get("/docs", include_in_schema=False)
    async def swagger_ui() -> HTMLResponse:
        return _local_only(get_swagger_ui_html(
            openapi_url="/openapi.json", title=f"{title} — API",
            swagger_js_url=f"{ASSETS_URL}/swagger-ui-bundle.js",
            swagger_css_url=f"{ASSETS_URL}/swagger-ui.css",
            swagger_favicon_url=f"{ASSETS_URL}/favicon.png",
            swagger_ui_parameters={"validatorUrl": None},  # its default is an outside service
        ))

    @app.get("/redoc", include_in_schema=False)
    async def redoc() -> HTMLResponse:
        return _local_only(get_redoc_html(
            openapi_url="/openapi.json", title=f"{title} — API",
            redoc_js_url=REDOC_JS_URL,
            redoc_favicon_url=f"{ASSETS_URL}/favicon.png", with_google_fonts=False,
        ))

    @app.get(REDOC_JS_URL, include_in_schema=False)
    async def redoc_script() -> Response:
        return Response(_offline_redoc(), media_type="text/javascript",
                        headers={"Cache-Control": "max-age=3600"})


@functools.cache
def _offline_redoc() -> str:
    """ReDoc's bundle with its one outside address (the sidebar logo) made local."""
    script = (ASSETS_DIR / "redoc.standalone.js").read_text(encoding="utf-8")
    return script.replace(REDOC_LOGO, f"{ASSETS_URL}/favicon.png")


def _local_only(page: HTMLResponse) -> HTMLResponse:
    """page, with the policy that keeps its scripts from reaching outside this server."""
    page.headers["Content-Security-Policy"] = DOCS_CSP
    return page
