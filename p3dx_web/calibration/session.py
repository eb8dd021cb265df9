"""`Calibration`: the wheel check and UMBmark's squares, driven by the server, step by step.

One procedure at a time, on the asyncio loop. Each run drives its legs with the motion runner
(in-process), from the host pose marked at its start, then stops and waits for where the
robot really is (the operator's tape, or the demo's ground truth). A run that does not finish
(e-stop, link loss, teleop, a new motion) is marked failed and can be repeated; abandoning
ends the procedure; nothing is applied until `apply`, which changes the host reckoner and
the profile together, or neither.
"""

from __future__ import annotations

import asyncio
import logging
import math
from dataclasses import asdict
from enum import StrEnum
from typing import Any

from p3dx_web.calibration import umbmark
from p3dx_web.calibration.profile_store import ProfileStore
from p3dx_web.calibration.runs import Run, RunState, TruthSource, square_legs, straight_leg
from p3dx_web.calibration.wheel_check import WheelCheck, check
from p3dx_web.control.controller import CommandRefused, RobotController
from p3dx_web.core.types import Pose
from p3dx_web.motion.base import Limits, Motion
from p3dx_web.motion.runner import MotionRunner
from p3dx_web.odometry.reckoner import Geometry
from protocol import ConfigRobot

log = logging.getLogger(__name__)
SQUARE_LINEAR, SQUARE_ANGULAR = 0.4, 1.0
"""m/s, rad/s the squares are driven at (UMBmark wants them slow and alike)."""
CHECK_LINEAR = 0.2
"""m/s for the wheel check: a 2:1 mismatch drives one wheel at twice this."""
POLL = 0.05
MAX_ATTEMPTS = 10
"""Times a run measured from the truth is driven again by itself for lost answers."""
REST_WAIT = 0.3
"""s to let the robot stand still after the last leg before its end is read."""
RESET_NOTE = ("The host uses the new geometry at once. The board takes Config_Robot only in "
              "Config, which the stock firmware cannot re-enter from Run: it gets the new "
              "profile after its next reset (reset button or power; in the demo, Power-cycle), "
              "then put it back in Run.")


class Step(StrEnum):
    """Where the procedure is."""

    IDLE = "idle"
    DRIVING = "driving"
    AWAITING = "awaiting_measurement"
    READY = "ready"
    """The next run waits for the operator (robot on the start mark): POST next."""
    RUN_FAILED = "run_failed"
    DONE = "done"
    ABANDONED = "abandoned"


class CalibrationRefused(CommandRefused):
    """The request does not fit where the procedure is (→ 409, nothing changed)."""


class Calibration:
    """The current (or last) procedure, its runs and results, and the apply step."""

    def __init__(self, controller: RobotController, runner: MotionRunner,
                 profile: ProfileStore, truth: TruthSource | None, limits: Limits) -> None:
        self.controller, self.runner, self.profile = controller, runner, profile
        self.truth_source = truth
        self.limits = limits
        self.kind: str | None = None
        self.step = Step.IDLE
        self.reason: str | None = None
        self.measure = "operator"
        self.side = 0.0
        self.runs: list[Run] = []
        self.geometry: Geometry | None = None
        self.wheel: WheelCheck | None = None
        self.wheel_applied: ConfigRobot | None = None
        self.result: umbmark.UmbmarkResult | None = None
        self.history: list[dict[str, Any]] = []
        """Every finished set of squares: E_max,syst and the geometry they were driven with."""
        self.applied: dict[str, Any] | None = None
        self._task: asyncio.Task[None] | None = None
        self._motion: Motion | None = None

    # ---- starting ----

    def start_wheel_check(self, distance: float, measure: str) -> None:
        """Drive `distance` m straight, then compare each wheel's ticks with its setting."""
        self._begin("wheel_check", measure, distance, [Run(0, "straight")])

    def start_squares(self, side: float, runs: int, measure: str) -> None:
        """runs squares CW, then runs CCW, of `side` m; UMBmark once all are measured."""
        board = self.controller.config.robot
        geometry = self.host_geometry()
        if board is not None and (board.ticks_per_revolution_left,
                                  board.ticks_per_revolution_right) != (
                geometry.ticks_per_revolution_left, geometry.ticks_per_revolution_right):
            raise CalibrationRefused(
                "the board still counts with ticks per revolution "
                f"{board.ticks_per_revolution_left}/{board.ticks_per_revolution_right} and the "
                f"host with {geometry.ticks_per_revolution_left}/"
                f"{geometry.ticks_per_revolution_right}: reset the board so it takes the "
                "profile (demo: Power-cycle), put it in Run, then drive the squares")
        plan = [Run(i, "cw") for i in range(runs)] + [Run(runs + i, "ccw") for i in range(runs)]
        self._begin("squares", measure, side, plan)

    def _begin(self, kind: str, measure: str, side: float, runs: list[Run]) -> None:
        if self.step in (Step.DRIVING, Step.AWAITING, Step.READY, Step.RUN_FAILED):
            raise CalibrationRefused(f"a {self.kind} is in progress ({self.step.value}): "
                                     "finish or abandon it first (DELETE /api/calibration)")
        if measure == "truth" and self.truth_source is None:
            raise CalibrationRefused('"measure": "truth" needs the demo (there is no ground '
                                     'truth on a real robot): use "operator"')
        self._refuse_to_drive()
        self.kind, self.measure, self.side, self.runs = kind, measure, side, runs
        self.geometry = self.host_geometry()
        self.result, self.reason = None, None
        if kind == "wheel_check":
            self.wheel = None
        self._drive_next()

    # ---- the operator's side ----

    def measurement(self, x: float, y: float) -> None:
        """Where the robot really is (start frame) for the run awaiting it; ValueError if silly."""
        run = self._current()
        if self.step is not Step.AWAITING or run is None or run.state is not RunState.AWAITING:
            raise CalibrationRefused("no run is waiting for a measurement")
        self._take(run, (x, y))

    def next_run(self) -> None:
        """Start the next run (the robot is on its start mark), or repeat the failed one."""
        if self.step not in (Step.READY, Step.RUN_FAILED):
            raise CalibrationRefused(f"nothing to start: the procedure is {self.step.value}")
        self._refuse_to_drive()
        self._drive_next()

    def abandon(self, reason: str = "abandoned by the operator") -> bool:
        """End the procedure now (the robot stops; nothing is applied); False if none ran."""
        if self.step in (Step.IDLE, Step.DONE, Step.ABANDONED):
            return False
        if self._task is not None:
            self._task.cancel()
        if self._motion is not None and self._motion.running and self.runner.motion is self._motion:
            self.runner.cancel(f"calibration {reason}")
        self.step, self.reason = Step.ABANDONED, reason
        log.info("calibration %s", reason)
        self.controller.state_changed()
        return True

    def apply(self) -> dict[str, Any]:
        """The corrected geometry into the host reckoner and the profile (both or neither)."""
        if self.kind != "squares" or self.step is not Step.DONE or self.result is None:
            raise CalibrationRefused("no finished calibration to apply")
        if self.applied is not None and self.applied.get("result") is self.result:
            raise CalibrationRefused("this calibration is applied already")
        if self.host_geometry() != self.geometry:
            raise CalibrationRefused("the geometry changed since these squares were driven "
                                     "(a Config_Robot was accepted): drive them again")
        assert self.geometry is not None
        corrected = self.result.corrected
        robot = ConfigRobot(corrected.baseline, corrected.circumference_left,
                            corrected.circumference_right,
                            self.geometry.ticks_per_revolution_left,
                            self.geometry.ticks_per_revolution_right)
        written = self._apply_robot(robot)
        self.applied = {"result": self.result, "robot": robot, "written": written}
        self.history[-1]["applied"] = True
        return self.applied_view() or {}

    def _apply_robot(self, robot: ConfigRobot) -> str | None:
        """Profile first (it may fail on the file), then the host: nothing half-applied."""
        Geometry.of(robot)  # ValueError for geometry no reckoner could use
        path = self.profile.set_robot(robot)
        self.controller.odometry.on_config(robot)
        log.info("calibration applied: %s (profile %s)", robot, path or "in memory")
        return None if path is None else str(path)

    # ---- reading ----

    def host_geometry(self) -> Geometry:
        """The geometry the host reckoner uses now."""
        return self.controller.odometry.reckoner.latest_geometry

    def status(self) -> dict[str, Any]:
        """The API's view of the procedure."""
        current = self._current()
        return {
            "kind": self.kind, "state": self.step.value, "reason": self.reason,
            "measure": self.measure, "side": self.side,
            "current": None if current is None else current.index,
            "runs": [run.as_dict() for run in self.runs],
            "geometry": None if self.geometry is None else asdict(self.geometry),
            "host_geometry": asdict(self.host_geometry()),
            "wheel_check": None if self.wheel is None else wheel_view(self.wheel),
            "result": None if self.result is None else result_view(self.result),
            "history": self.history,
            "applied": self.applied_view(),
            "board_note": RESET_NOTE,
        }

    def applied_view(self) -> dict[str, Any] | None:
        """What was last applied, and where."""
        robot = self.wheel_applied if self.applied is None else self.applied["robot"]
        if robot is None:
            return None
        board = self.controller.config.robot
        return {"robot": {k: getattr(robot, k) for k in ConfigRobot.__dataclass_fields__},
                "written": None if self.applied is None else self.applied["written"],
                "board_has_it": board == robot, "note": RESET_NOTE}

    # ---- internals ----

    def _refuse_to_drive(self) -> None:
        """The safety model's one rule, as for /api/velocity; then a stalled link, whose lost
        answers would spoil the run's measurement."""
        self.controller.refuse_unless_free()
        if self.controller.link.stats.stalled:
            raise CalibrationRefused("the board has stopped answering (the link is stalled): "
                                     "wait until it answers again")

    def _current(self) -> Run | None:
        return next((r for r in self.runs if r.state is not RunState.MEASURED), None)

    def _drive_next(self) -> None:
        run = self._current()
        assert run is not None
        self.step, self.reason = Step.DRIVING, None
        cancels = self.runner.cancels  # a DELETE /api/motion from here on ends the run
        self._task = asyncio.get_running_loop().create_task(self._drive(run, cancels))
        self.controller.state_changed()

    async def _drive(self, run: Run, cancels: int) -> None:
        try:
            await self._drive_legs(run, cancels)
        except asyncio.CancelledError:
            if run.state is RunState.DRIVING:
                run.fail("abandoned")
            raise
        except Exception as exc:  # never leave a run driving: it is failed and repeatable
            log.exception("calibration run %d", run.index)
            self._fail(run, f"{type(exc).__name__}: {exc}")

    async def _drive_legs(self, run: Run, cancels: int) -> None:
        pose = self._host_pose()
        if pose is None:
            self._fail(run, "no odometry yet")
            return
        run.begin(pose, self._truth(), self._ticks())
        gaps = self._gaps()
        if run.direction == "straight":
            limits = self.limits.tighter(CHECK_LINEAR, SQUARE_ANGULAR)
            legs = straight_leg(self.side, limits)
        else:
            limits = self.limits.tighter(SQUARE_LINEAR, SQUARE_ANGULAR)
            legs = square_legs(pose, self.side, run.direction, limits)
        for leg in legs:
            if self.runner.cancels != cancels:  # DELETE /api/motion between two legs
                self._fail(run, "cancelled by the API")
                return
            if self.host_geometry() != self.geometry:
                self._fail(run, "the geometry changed during the calibration")
                return
            self._motion = leg
            try:
                self.runner.start(leg)
            except Exception as exc:  # CommandRefused, LinkClosed: not safe to drive
                self._fail(run, str(exc))
                return
            while leg.running and self.runner.motion is leg:
                await asyncio.sleep(POLL)
            if leg.state.value != "done":
                self._fail(run, f"{leg.kind} {leg.state.value}: {leg.reason}")
                return
        await asyncio.sleep(REST_WAIT)
        if self.runner.cancels != cancels:  # asked to stop after the last leg: no next run
            self._fail(run, "cancelled by the API")
            return
        end = self._host_pose()
        assert end is not None
        run.finish(end, self._truth(), self._ticks())
        run.extra["gaps"] = lost = self._gaps() - gaps
        if lost > 0:  # their ticks are gone: the reckoner estimated, the run did not measure
            self._fail(run, f"{lost} status answer{'s' if lost > 1 else ''} lost during the "
                            "run (their ticks are gone, the odometry bridged them): drive it "
                            "again")
            if self.measure == "truth" and run.attempts < MAX_ATTEMPTS:
                self._drive_next()  # unattended: the robot is at rest, nothing else is wrong
            return
        self.step = Step.AWAITING
        if self.measure == "truth" and run.truth is not None:
            self._take(run, run.truth)
        self.controller.state_changed()

    def _take(self, run: Run, measured: tuple[float, float]) -> None:
        """A run's measurement (checked before anything changes), then what follows it."""
        x, y = measured
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ValueError("the measurement must be finite numbers (m)")
        if run.direction == "straight":
            assert self.geometry is not None and run.ticks is not None
            verdict = check(run.ticks, (x, y), self.geometry, self.side)
            if verdict.mismatch:
                self._fix_wheels(verdict)  # OSError: the profile file, nothing changed
            run.measured, run.state = (x, y), RunState.MEASURED
            self.wheel = verdict
            self._done()
            return
        assert run.odometry is not None
        error = math.hypot(x - run.odometry[0], y - run.odometry[1])
        if error > self.side:
            raise ValueError(f"the robot would be {error:.2f} m from where its odometry says, "
                             f"more than the square's side ({self.side:g} m): check the "
                             "measurement (metres, x forward from the start mark, y left)")
        run.measured, run.state = (x, y), RunState.MEASURED
        if self._current() is not None:
            if self.measure == "truth":
                self._drive_next()
            else:
                self.step = Step.READY
            return
        self._finish_squares()

    def _finish_squares(self) -> None:
        assert self.geometry is not None
        cw = [r.error for r in self.runs if r.direction == "cw" and r.error is not None]
        ccw = [r.error for r in self.runs if r.direction == "ccw" and r.error is not None]
        g = self.geometry
        try:
            self.result = umbmark.estimate(self.side, cw, ccw, umbmark.Geometry(
                g.baseline, g.circumference_left, g.circumference_right))
        except ValueError as exc:
            self.step, self.reason = Step.DONE, f"no correction: {exc}"
            return
        self.history.append({"side": self.side, "runs": len(cw), "measure": self.measure,
                             "e_max_syst": self.result.e_max_syst, "geometry": asdict(g),
                             "applied": False})
        self._done()

    def _fix_wheels(self, verdict: WheelCheck) -> None:
        assert self.geometry is not None
        g = self.geometry
        robot = ConfigRobot(g.baseline, g.circumference_left, g.circumference_right,
                            verdict.left.suggested, verdict.right.suggested)
        written = self._apply_robot(robot)
        self.wheel_applied = robot
        self.applied = None
        log.warning("wheel check: %s; profile %s", verdict.advice(), written or "in memory")

    def _done(self) -> None:
        self.step = Step.DONE
        self.controller.state_changed()

    def _fail(self, run: Run, reason: str) -> None:
        run.fail(reason)
        self.step, self.reason = Step.RUN_FAILED, f"run {run.index + 1} failed: {reason}"
        log.warning("calibration %s", self.reason)
        self.controller.state_changed()

    def _host_pose(self) -> Pose | None:
        message = self.controller.latest_odometry
        if message is None:
            return None
        pose = message["pose"]
        return Pose(pose["x"], pose["y"], pose.get("theta_unwrapped", pose["theta"]))

    def _gaps(self) -> int:
        """Status answers lost so far (their ticks are gone; the reckoner bridged them)."""
        return self.controller.odometry.lost_total

    def _truth(self) -> Pose | None:
        return None if self.truth_source is None else self.truth_source()

    def _ticks(self) -> tuple[float, float]:
        return self.controller.odometry.reckoner.wheel_ticks


def wheel_view(verdict: WheelCheck) -> dict[str, Any]:
    """The wheel check as the API shows it."""
    return {"left": asdict(verdict.left), "right": asdict(verdict.right), "turn": verdict.turn,
            "length": verdict.length, "mismatch": verdict.mismatch, "advice": verdict.advice()}


def result_view(result: umbmark.UmbmarkResult) -> dict[str, Any]:
    """UMBmark's figures as the API shows them (radius null when the sides are straight)."""
    out = asdict(result)
    out["radius"] = None if math.isinf(result.radius) else result.radius
    out["cw_center"] = {"x": result.cw_center[0], "y": result.cw_center[1]}
    out["ccw_center"] = {"x": result.ccw_center[0], "y": result.ccw_center[1]}
    return out
