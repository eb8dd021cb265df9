"""Read-only endpoints: health, info, full state, latest odometry."""

from __future__ import annotations

import math
import time
from dataclasses import asdict
from typing import Any

from fastapi import APIRouter, HTTPException, Request

from p3dx_web import __version__
from p3dx_web.api.deps import AppSettings, Controller
from p3dx_web.core.schemas import config_body

router = APIRouter(prefix="/api", tags=["state"])


@router.get("/health")
async def health(controller: Controller) -> dict[str, Any]:
    """`ok` whenever the process is up; also says whether the robot link is up."""
    return {"status": "ok", "link_connected": controller.link.connected}


@router.get("/info")
async def info(request: Request, settings: AppSettings) -> dict[str, Any]:
    """What the page needs to start: version, viser URL, limits, whether a token is required."""
    return {
        "version": __version__,
        "viser_url": getattr(request.app.state, "viser_url", None),
        "demo": settings.demo,
        "poll_hz": settings.poll_hz,
        "limits": {"max_linear": settings.max_linear, "max_angular": settings.max_angular},
        "token_required": settings.token is not None,
        "firmware": settings.firmware,
    }


@router.get("/state")
async def state(request: Request, controller: Controller) -> dict[str, Any]:
    """Mode, link counters (`stalled`: the board went silent), recent unsolicited frames
    (`events`: fault pin, UART errors), latest odometry (the host's pose; the board's as
    `firmware`) and `odometry_age` (s since the last status answer; null before the first),
    accepted config, command, e-stop; in demo the ground truth and the drift."""
    link = controller.link
    command = controller.wire_command
    return {
        "mode": controller.mode.value,
        "link": {
            "connected": link.connected, "url": link.url, **asdict(link.stats),
            "events": [event.as_dict() for event in list(link.events)],
        },
        "odometry": controller.latest_odometry,
        "odometry_age": odometry_age(controller.latest_odometry),
        "config": config_body(controller.config.robot, controller.config.pid,
                              controller.config.led),
        "command": {"linear": command.linear, "angular": command.angular,
                    "source": command.source},
        "emergency": controller.emergency_state(),
        "firmware": controller.settings.firmware,
        "configured": controller.health.configured,
        "needs_reset": controller.health.needs_reset,
        "warnings": controller.warnings(),
        "driver": controller.driver,
        "odometry_clients": request.app.state.odometry_fanout.clients,
        **demo_truth(request, controller.latest_odometry),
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
    if odometry is not None:
        out["drift"] = {"host": _drift(odometry["pose"], truth),
                        "firmware": _drift(odometry["firmware"], world)}
    return out


def _drift(estimate: dict[str, Any], truth: Any) -> dict[str, float]:
    """Position (m) and heading (rad, signed, wrapped) error of an estimate."""
    heading = math.remainder(estimate["theta"] - truth.theta, math.tau)
    return {"position": math.hypot(estimate["x"] - truth.x, estimate["y"] - truth.y),
            "heading": heading}


@router.get("/odometry", responses={503: {"description": "no odometry yet"}})
async def odometry(controller: Controller) -> dict[str, Any]:
    """The latest odometry with its `age` (s since that status answer); 503 before the first."""
    latest = controller.latest_odometry
    if latest is None:
        raise HTTPException(503, "no odometry yet (the robot has not reported in Run mode)")
    return {**latest, "age": odometry_age(latest)}


def odometry_age(odometry: dict[str, Any] | None) -> float | None:
    """Seconds since the status answer that odometry came from (None before the first)."""
    if odometry is None:
        return None
    return max(0.0, time.time() - float(odometry["stamp"]))
