"""Read-only endpoints: health, info, full state, latest odometry."""

from __future__ import annotations

import math
from dataclasses import asdict
from typing import Any

from fastapi import APIRouter, Request

from p3dx_web import __version__
from p3dx_web.api.deps import AppSettings, Controller
from p3dx_web.api.routers.odometry import current_odometry
from p3dx_web.core.schemas import config_body

router = APIRouter(prefix="/api", tags=["state"])


@router.get("/health")
async def health(controller: Controller) -> dict[str, Any]:
    """`ok` whenever the process is up; also says whether the robot link is up."""
    return {"status": "ok", "link_connected": controller.link.connected}


@router.get("/info")
async def info(request: Request, settings: AppSettings) -> dict[str, Any]:
    """What the page needs to start: version, viser URL, limits, whether a token is required,
    and `replay`: the recording's file name when this server replays one (read-only)."""
    return {
        "version": __version__,
        "viser_url": getattr(request.app.state, "viser_url", None),
        "demo": settings.demo,
        "poll_hz": settings.poll_hz,
        "limits": {"max_linear": settings.max_linear, "max_angular": settings.max_angular},
        "token_required": settings.token is not None,
        "firmware": settings.firmware,
        "replay": settings.replay.name if settings.replay is not None else None,
    }


@router.get("/state")
async def state(request: Request, controller: Controller,
                settings: AppSettings) -> dict[str, Any]:
    """Mode, link counters (`stalled`: the board went silent; `answering`: false since a
    request drew no answer), recent unsolicited frames (`events`: fault pin, UART errors),
    the odometry (the host's pose; the board's as `firmware`; past three poll periods without
    a status answer `stale`, with `twist` null) and `odometry_age` (s since the last status
    answer; null before the first), accepted config, command, e-stop; in demo the ground
    truth and the drift."""
    link = controller.link
    board = controller.board_state()
    command = controller.wire_command
    odometry = current_odometry(controller, settings)
    return {
        "mode": controller.mode.value,
        "link": {
            "connected": link.connected, "url": link.url, **asdict(link.stats),
            "events": [event.as_dict() for event in list(link.events)],
        },
        "odometry": odometry,
        "odometry_age": odometry["age"],
        "config": config_body(controller.config.robot, controller.config.pid,
                              controller.config.led),
        "command": {"linear": command.linear, "angular": command.angular,
                    "source": command.source},
        "emergency": controller.emergency_state(),
        "firmware": controller.settings.firmware,
        "configured": board.configured,
        "needs_reset": (board.hazard.message if board.hazard is not None
                        and board.hazard.needs_reset else None),
        "blocker": None if board.blocker is None else board.blocker.as_dict(),
        "board": board.as_dict(),
        "warnings": list(board.warnings),
        "driver": controller.driver,
        "odometry_clients": request.app.state.odometry_fanout.clients,
        **demo_truth(request, odometry),
    }


def demo_truth(request: Request, odometry: dict[str, Any] | None) -> dict[str, Any]:
    """In demo: the emulator's true pose in the odom frame of the last reset, and how far
    each estimate has drifted from it (the board's in its own frame, set at power-up)."""
    board = getattr(request.app.state, "demo", None)
    world = board.truth.world() if board is not None else None
    truth = board.truth.odom() if board is not None else None
    if world is None or truth is None:
        return {}
    out: dict[str, Any] = {"truth": {"x": truth.x, "y": truth.y, "theta": truth.theta}}
    if odometry is not None and odometry["firmware"] is not None:
        out["drift"] = {"host": _drift(odometry["pose"], truth),
                        "firmware": _drift(odometry["firmware"], world)}
    return out


def _drift(estimate: dict[str, Any], truth: Any) -> dict[str, float]:
    """Position (m) and heading (rad, signed, wrapped) error of an estimate."""
    heading = math.remainder(estimate["theta"] - truth.theta, math.tau)
    return {"position": math.hypot(estimate["x"] - truth.x, estimate["y"] - truth.y),
            "heading": heading}
