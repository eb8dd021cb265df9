"""Odometry calibration: the wheel check, UMBmark's squares, the measurement, apply, profile."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from fastapi import APIRouter, Depends, HTTPException, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import PlainTextResponse
from pydantic import BeforeValidator, Field

from p3dx_web.calibration.session import Calibration
from p3dx_web.core.schemas import Strict, integral_float_as_int

router = APIRouter(prefix="/api/calibration", tags=["calibration"])
Measure = Literal["truth", "operator"]
Metres = Annotated[float, Field(ge=-100.0, le=100.0, allow_inf_nan=False, description="m")]


class SquaresRequest(Strict):
    """UMBmark: `runs` squares of side `side` m clockwise, then as many counter-clockwise."""

    side: Annotated[float, Field(ge=0.3, le=10.0, allow_inf_nan=False)] = 2.0
    runs: Annotated[int, Field(ge=1, le=20), BeforeValidator(integral_float_as_int)] = 5
    measure: Measure = "operator"


class WheelCheckRequest(Strict):
    """Drive `distance` m straight and compare each wheel's ticks with its setting."""

    distance: Annotated[float, Field(ge=0.3, le=10.0, allow_inf_nan=False)] = 1.0
    measure: Measure = "operator"


class Measurement(Strict):
    """Where the robot's axle centre really is, from the start mark: x forward, y left (m)."""

    x: Metres
    y: Metres


def get_calibration(request: Request) -> Calibration:
    """The app's calibration procedure (made in the lifespan)."""
    calibration: Calibration | None = getattr(request.app.state, "calibration", None)
    if calibration is None:  # a replay has no robot to calibrate
        raise HTTPException(404, "no robot to calibrate (this server replays a recording)")
    return calibration


Procedure = Annotated[Calibration, Depends(get_calibration)]
REFUSED: dict[int | str, dict[str, Any]] = {
    409: {"description": "refused: not in Run, e-stop latched, or not at this step"},
    503: {"description": "robot link down"},
}


def unprocessable(field: str, value: Any, message: str) -> RequestValidationError:
    """A 422 naming the field, like pydantic's own."""
    return RequestValidationError([{"type": "value_error", "loc": ("body", field),
                                    "input": value, "msg": message}])


@router.get("")
async def calibration_state(calibration: Procedure) -> dict[str, Any]:
    """The procedure: step, runs (odometry end, measured, error), wheel check, UMBmark result,
    history of E_max,syst, what was applied and whether the board has it yet."""
    return calibration.status()


@router.post("", status_code=202, responses=REFUSED)
async def start_squares(body: SquaresRequest, calibration: Procedure) -> dict[str, Any]:
    """Start UMBmark: the robot drives the first square from where it stands (the start mark)."""
    calibration.start_squares(body.side, body.runs, body.measure)
    return calibration.status()


@router.post("/wheel-check", status_code=202, responses=REFUSED)
async def start_wheel_check(body: WheelCheckRequest, calibration: Procedure) -> dict[str, Any]:
    """Drive straight `distance` m from the start mark, then measure where the robot is."""
    calibration.start_wheel_check(body.distance, body.measure)
    return calibration.status()


@router.post("/measurement", responses=REFUSED)
async def measurement(body: Measurement, calibration: Procedure) -> dict[str, Any]:
    """Where the robot really is for the run waiting for it (422 if it cannot be: nothing
    changes)."""
    try:
        calibration.measurement(body.x, body.y)
    except ValueError as exc:
        raise unprocessable("x", [body.x, body.y], str(exc)) from exc
    except OSError as exc:  # the wheel check's correction could not be written: not taken
        raise HTTPException(409, f"not taken: the profile could not be written ({exc})") from exc
    return calibration.status()


@router.post("/next", status_code=202, responses=REFUSED)
async def next_run(calibration: Procedure) -> dict[str, Any]:
    """Drive the next run (the robot stands on its start mark), or repeat the failed one."""
    calibration.next_run()
    return calibration.status()


@router.delete("")
async def abandon(calibration: Procedure) -> dict[str, Any]:
    """Abandon the procedure: the robot stops, nothing is applied."""
    calibration.abandon()
    return calibration.status()


@router.post("/apply", responses=REFUSED)
async def apply(calibration: Procedure) -> dict[str, Any]:
    """Use the corrected geometry in the host at once and in the profile the board gets at
    its next reset (written back to --profile when one was given)."""
    try:
        calibration.apply()
    except ValueError as exc:
        raise unprocessable("profile", None, f"not applied: {exc}") from exc
    except OSError as exc:
        raise HTTPException(409, f"not applied: the profile could not be written ({exc})") from exc
    return calibration.status()


@router.get("/profile.toml", response_class=PlainTextResponse, responses={
    200: {"content": {"application/toml": {"schema": {"type": "string"}}},
          "description": "the profile as TOML"}})
async def profile_toml(calibration: Procedure) -> PlainTextResponse:
    """The profile the board gets at its next Config, as TOML (the corrected [robot] in it)."""
    store = calibration.profile
    text = store.text()
    robot = store.robot()
    if store.path is None and robot is None:
        text += "\n# no [robot] table yet: apply a calibration first\n"
    return PlainTextResponse(text, media_type="application/toml", headers={
        "Content-Disposition": 'attachment; filename="p3dx-profile.toml"'})
