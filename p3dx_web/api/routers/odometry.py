"""`GET /api/odometry`: the host's pose in every mode; `POST /api/odometry/reset`: restart it
(the board's cannot be reset)."""

from __future__ import annotations

import time
from typing import Any

from fastapi import APIRouter, Request

from p3dx_web.api.deps import AppSettings, Controller
from p3dx_web.control.controller import CommandRefused, RobotController
from p3dx_web.core.schemas import OdometryReset
from p3dx_web.core.settings import Settings
from p3dx_web.odometry.keeper import stale_after

router = APIRouter(prefix="/api/odometry", tags=["odometry"])
BOARD_NOTE = ("the board's own pose is unchanged: the firmware can only reset it at power-up; "
              "it stays in every odometry message as \"firmware\"")


def current_odometry(controller: RobotController, settings: Settings) -> dict[str, Any]:
    """The latest status message while fresh, else the host pose held (`stale`, no twist)."""
    return controller.odometry.current(time.time(), controller.latest_odometry,
                                       stale_after(settings.poll_hz))


@router.get("")
async def odometry(controller: Controller, settings: AppSettings) -> dict[str, Any]:
    """The host's odometry in every mode, with its `age` (s since the status answer it
    comes from; null before the first) and `stale`: past three poll periods without a status
    answer (Config, Emergency, a silent board) it is the pose held there, `twist` null."""
    return current_odometry(controller, settings)


@router.post("/reset")
async def reset(request: Request, controller: Controller,
                body: OdometryReset | None = None) -> dict[str, Any]:
    """Set the host pose (origin without a body) and clear its covariance and gap count."""
    motions = getattr(request.app.state, "motions", None)
    if motions is not None and motions.motion is not None and motions.motion.running:
        raise CommandRefused("not while a motion (or a calibration run) is under way: it "
                             "closes on this pose; cancel it first (DELETE /api/motion)")
    target = body or OdometryReset()
    pose = controller.odometry.reset(target.x, target.y, target.theta)
    controller.publish_origin("reset")  # a replay starts a new odom frame here too
    board = getattr(request.app.state, "demo", None)
    if board is not None:
        board.truth.rebase(pose)
    latest = controller.latest_odometry
    return {
        "pose": {"x": pose.x, "y": pose.y, "theta": pose.theta},
        "covariance_cleared": True,
        "firmware_reset": False,
        "firmware": latest["firmware"] if latest else None,
        "note": BOARD_NOTE,
    }
