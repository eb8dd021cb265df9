"""Motions the server runs itself: POST starts one (replacing any), GET shows it, DELETE ends it."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Depends, HTTPException, Query, Request
from fastapi.exceptions import RequestValidationError

from p3dx_web.api.deps import AppSettings
from p3dx_web.core.schemas import (
    DriveMotion,
    GotoMotion,
    MotionRequest,
    MotionStarted,
    MotionStatus,
    PathMotion,
    TurnMotion,
)
from p3dx_web.core.settings import Settings
from p3dx_web.motion.base import Limits, Motion
from p3dx_web.motion.moves import Drive, GoTo, Turn
from p3dx_web.motion.pursuit import FollowPath
from p3dx_web.motion.runner import MotionRunner, server_limits

router = APIRouter(prefix="/api", tags=["motion"])


def get_runner(request: Request) -> MotionRunner:
    """The app's motion runner (made in the lifespan)."""
    runner: MotionRunner = request.app.state.motions
    return runner


Runner = Annotated[MotionRunner, Depends(get_runner)]
REFUSED: dict[int | str, dict[str, Any]] = {
    409: {"description": "refused before the wire (not in Run, e-stop latched)"},
    503: {"description": "robot link down"},
}


def build_motion(body: DriveMotion | TurnMotion | GotoMotion | PathMotion,
                 limits: Limits) -> Motion:
    """The planner/tracker for a validated request."""
    limits = limits.tighter(body.max_linear, body.max_angular)
    if isinstance(body, DriveMotion):
        return Drive(body.distance, limits)
    if isinstance(body, TurnMotion):
        return Turn(body.angle, limits)
    if isinstance(body, GotoMotion):
        return GoTo(body.x, body.y, body.theta, limits)
    return FollowPath([(x, y) for x, y in body.waypoints], limits)


def _within_server_limits(body: MotionRequest, settings: Settings) -> None:
    errors = [
        {"type": "less_than_equal", "loc": ("body", name), "input": value,
         "msg": f"{name} must be at most the server limit {limit}"}
        for name, value, limit in (("max_linear", body.max_linear, settings.max_linear),
                                   ("max_angular", body.max_angular, settings.max_angular))
        if value is not None and value > limit
    ]
    if errors:
        raise RequestValidationError(errors)


@router.post("/motion", status_code=202, responses=REFUSED)
async def start_motion(body: MotionRequest, runner: Runner, settings: AppSettings
                       ) -> MotionStarted:
    """Start a motion (a running one is cancelled first); it runs at the poll rate.

    `drive` {distance}, `turn` {angle}, `goto` {x, y, theta?}, `path` {waypoints}; each with
    optional `max_linear`/`max_angular` at most the server's. Follow it on GET /api/motion, or
    on /ws/teleop and /ws/odometry (`motion`). Teleop input, the e-stop, a mode change, a link
    loss or stall, a gap in odometry or no progress for 3 s end it, and zero goes out.
    """
    _within_server_limits(body, settings)
    motion_id = runner.start(build_motion(body, server_limits(settings)))
    return MotionStarted(id=motion_id, state="running")


@router.get("/motion", responses={404: {"description": "no motion has been started"}})
async def motion_status(runner: Runner) -> MotionStatus:
    """The current or last motion: state, progress, what remains, why it ended."""
    status = runner.status()
    if status is None:
        raise HTTPException(404, "no motion has been started")
    return MotionStatus(**status)


CancelledBy = Annotated[str | None, Query(max_length=16, pattern=r"^(page|rest)$", description=(
    "who cancels, for the reason shown: `page` (a dashboard's Cancel button) or `rest` "
    "(the default)"))]


@router.delete("/motion", responses={404: {"description": "no motion has been started"}})
async def cancel_motion(runner: Runner, by: CancelledBy = None) -> MotionStatus:
    """Cancel the running motion (zero goes out at once); the last one is shown either way.

    Its reason says who: "cancelled from a dashboard" (`?by=page`) or "cancelled by a REST
    client"."""
    runner.cancel("cancelled from a dashboard" if by == "page" else "cancelled by a REST client")
    status = runner.status()
    if status is None:
        raise HTTPException(404, "no motion has been started")
    return MotionStatus(**status)
