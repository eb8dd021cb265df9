"""Replay endpoints (play, pause, seek, speed) and the read-only guard of a replaying server."""

from __future__ import annotations

import json
from typing import Annotated, Any

from fastapi import APIRouter, HTTPException, Request
from pydantic import Field
from starlette.types import ASGIApp, Receive, Scope, Send

from p3dx_web.core.schemas import Strict

router = APIRouter(prefix="/api", tags=["replay"])
READS = frozenset({"GET", "HEAD", "OPTIONS"})
REPLAYING = {"result": "replaying",
             "detail": "this server replays a recording: driving and configuration are off"}


class ReplayControl(Strict):
    """Any of: play or pause, speed (×), playhead (s from the recording's start)."""

    playing: bool | None = None
    speed: Annotated[float | None, Field(gt=0.0, le=100.0, allow_inf_nan=False)] = None
    position: Annotated[float | None, Field(ge=0.0, allow_inf_nan=False)] = None


def _player(request: Request) -> Any:
    player = getattr(request.app.state, "replay", None)
    if player is None:
        raise HTTPException(404, "not replaying: start the server with --replay FILE")
    return player


@router.get("/replay", responses={404: {"description": "not replaying"}})
async def replay_status(request: Request) -> dict[str, Any]:
    """File, playing, speed, position and duration (s), and the recorded odometry there."""
    return dict(_player(request).status())


@router.post("/replay", responses={404: {"description": "not replaying"}})
async def replay_control(body: ReplayControl, request: Request) -> dict[str, Any]:
    """Play, pause, seek or change speed; answers the new status."""
    player = _player(request)
    player.control(playing=body.playing, speed=body.speed, position=body.position)
    return dict(player.status())


class ReplayGuard:
    """ASGI middleware of a replaying server: changing requests get 409 `replaying`
    (except the replay controls), and the teleop WebSocket is refused."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        path = scope.get("path", "")
        if scope["type"] == "http" and scope["method"] not in READS \
                and path.startswith("/api/") and not path.startswith("/api/replay"):
            body = json.dumps(REPLAYING).encode()
            await send({"type": "http.response.start", "status": 409,
                        "headers": [(b"content-type", b"application/json"),
                                    (b"content-length", str(len(body)).encode())]})
            await send({"type": "http.response.body", "body": body})
            return
        if scope["type"] == "websocket" and path == "/ws/teleop":
            await send({"type": "websocket.close", "code": 1008, "reason": "replaying"})
            return
        await self.app(scope, receive, send)
