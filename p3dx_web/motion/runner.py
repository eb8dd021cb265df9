"""`MotionRunner`: runs one motion at a time, next to the wire, on the host's pose estimate.

A `Listener` of the event bus: each `Odometry` event steps the motion with the message's
pose and commands its velocity through the arbiter as source `motion` (below teleop, above
REST). Whatever makes driving unsafe ends it with the reason and zero goes out: teleop input
(cancelled: a person took the stick), the e-stop (cancelled), a mode change, a link loss, or
no odometry for `ODOMETRY_GAP` s, a stalled link among them (failed). A shorter stall is
ridden out: the arbiter stops the robot once the motion's command is older than its timeout.
State changes are announced as a `StateChanged` (the teleop hub tells its clients) and ride
on every odometry message.
"""

from __future__ import annotations

import asyncio
import itertools
import logging
import math
import time
import uuid
from typing import Any

from p3dx_web.control.arbiter import MOTION
from p3dx_web.control.controller import CommandRefused, RobotController
from p3dx_web.core.events import (
    EstopChanged,
    Event,
    LinkStatus,
    ModeChanged,
    Odometry,
    StateChanged,
)
from p3dx_web.core.settings import HARDWARE_MAX_ANGULAR, HARDWARE_MAX_LINEAR, Settings
from p3dx_web.core.types import Pose
from p3dx_web.link.robot_link import LinkClosed
from p3dx_web.motion.base import Limits, Motion, MotionState
from p3dx_web.safety import hazards
from p3dx_web.safety.mode import RobotMode

log = logging.getLogger(__name__)
ODOMETRY_GAP = 1.0
"""s without a new pose before a running motion fails. The robot is stopped sooner: the
arbiter drops the motion's command once it is older than the command timeout (0.5 s)."""
JUMP_SLACK = 0.25
"""m or rad a pose may move between two answers beyond the robot's top speed (a lost answer
bridged by the reckoner, stamps bunched by a busy machine); a reset moves it further."""
WATCH_PERIOD = 0.05
"""s between the runner's own checks while a motion runs (odometry may have stopped)."""


class HeadingUnwrapper:
    """Continuous heading from wrapped ones (used when the message has no unwrapped heading)."""

    def __init__(self) -> None:
        self._last: float | None = None

    def __call__(self, theta: float) -> float:
        if self._last is not None:
            theta = self._last + math.remainder(theta - self._last, math.tau)
        self._last = theta
        return theta


def pose_of(message: dict[str, Any], unwrap: HeadingUnwrapper) -> Pose:
    """The pose an odometry message carries (its unwrapped heading if it has one)."""
    pose = message["pose"]
    theta = pose.get("theta_unwrapped")
    theta = unwrap(pose["theta"]) if theta is None else unwrap(theta)
    return Pose(float(pose["x"]), float(pose["y"]), theta)


class MotionRunner:
    """The current (or last) motion: started by the API, stepped by odometry, ended safely."""

    accepts = (Odometry, StateChanged, ModeChanged, LinkStatus, EstopChanged)

    def __init__(self, controller: RobotController) -> None:
        self.controller = controller
        self.cancels = 0
        """How many times `cancel` was called, a motion running or not."""
        self.motion: Motion | None = None
        self.id: str | None = None
        self.stamp = 0.0
        """Wall-clock time the current motion was started."""
        self._started = 0.0
        """Monotonic time it was started (teleop commands after it cancel it)."""
        self._last_pose = 0.0
        self._last_stamp: float | None = None
        """Stamp of the last odometry this motion was stepped with (gaps in it fail it)."""
        self._last_seen: Pose | None = None
        self._unwrap = HeadingUnwrapper()
        self._watch: asyncio.TimerHandle | None = None
        self._ids = itertools.count(1)
        self._session = uuid.uuid4().hex[:4]

    # ---- the API's side ----

    def start(self, motion: Motion) -> str:
        """Run motion now (replacing a running one); its id. CommandRefused/LinkClosed if unsafe."""
        self.controller.refuse_unless_free()
        previous = self.id
        if self.motion is not None and self.motion.running:
            self.motion.end(MotionState.CANCELLED, "replaced by a new motion")
        self.motion = motion
        self.id = f"{self._session}-{next(self._ids)}"
        self.stamp = time.time()
        self._started = self._last_pose = time.monotonic()
        self._last_stamp = self._last_seen = None
        log.info("motion %s (%s) started%s", self.id, motion.kind,
                 f", replacing {previous}" if previous else "")
        self._arm_watch()
        self._announce()
        return self.id

    def cancel(self, reason: str = "cancelled by the API") -> bool:
        """Cancel the running motion (zero goes out at once); False if none was running.
        Every call is counted (`cancels`), so a sequence of motions (a calibration run)
        asked to stop between two of them stops too."""
        self.cancels += 1
        return self._end(MotionState.CANCELLED, reason)

    def status(self) -> dict[str, Any] | None:
        """The current or last motion as the API shows it; None if there has been none."""
        motion = self.motion
        if motion is None:
            return None
        elapsed = None
        if motion.started is not None:
            end = motion.ended if motion.ended is not None else motion.last_step
            elapsed = None if end is None else max(0.0, end - motion.started)
        return {"id": self.id, "kind": motion.kind, "state": motion.state.value,
                "reason": motion.reason, "started": self.stamp, "elapsed": elapsed,
                "ideal_time": motion.ideal_time() if motion.started is not None else None,
                **motion.report()}

    def summary(self) -> dict[str, Any] | None:
        """The small form that rides on odometry and teleop state messages."""
        motion = self.motion
        if motion is None:
            return None
        progress = motion.report()["progress"] if motion.started is not None else 0.0
        return {"id": self.id, "kind": motion.kind, "state": motion.state.value,
                "reason": motion.reason, "progress": progress}

    # ---- the bus's side ----

    def on_event(self, event: Event) -> None:
        """Step the motion on odometry; end it when the robot can no longer drive it."""
        motion = self.motion
        if motion is None or not motion.running:
            return
        if isinstance(event, EstopChanged) and event.latched:
            self._end(MotionState.CANCELLED, "emergency stop")
        elif isinstance(event, LinkStatus) and not event.connected:
            self._end(MotionState.FAILED, f"link lost: {event.reason or 'disconnected'}")
        elif isinstance(event, ModeChanged) and event.mode != RobotMode.RUN.value:
            self._end(MotionState.FAILED, f"mode changed to {event.mode}")
        elif (self._check() and isinstance(event, Odometry) and not event.held
              and event.stamp >= self.stamp):
            self._step(event)  # (an answer from before the start, say before a reset, is old;
            # a held pose is no measurement)

    def stop(self) -> None:
        """The server is stopping: end the motion (the link's close sends zero)."""
        self._end(MotionState.CANCELLED, "server stopping")

    # ---- internals ----

    def _check(self) -> bool:
        """End the running motion if driving is no longer safe; True if it may go on."""
        controller = self.controller
        reason: tuple[MotionState, str] | None = None
        taker = self._taken_over()
        blocker = controller.model.blocker()
        if blocker is not None and blocker.code == hazards.ESTOP_LATCHED:
            reason = (MotionState.CANCELLED, "emergency stop")
        elif taker is not None:
            reason = (MotionState.CANCELLED, f"{taker} input took over")
        elif blocker is not None and blocker.code == hazards.LINK_DOWN:
            reason = (MotionState.FAILED, "link lost")
        elif blocker is not None and blocker.code == hazards.NOT_RUN:
            reason = (MotionState.FAILED, f"mode changed to {controller.mode.value}")
        elif blocker is not None:
            reason = (MotionState.FAILED, blocker.message)
        if reason is not None:
            self._end(*reason)
            return False
        return True

    def _taken_over(self) -> str | None:
        """A source that outranks motions (teleop, Foxglove) and commanded since the start: a
        person took over, and the motion must not resume when they let go."""
        arbiter = self.controller.arbiter
        for source in arbiter.sources_above(MOTION):
            taken = arbiter.last_command_at(source)
            if taken is not None and taken > self._started:
                return source
        return None

    def _step(self, event: Odometry) -> None:
        motion = self.motion
        assert motion is not None
        self._last_pose = time.monotonic()
        if self._last_stamp is not None and event.stamp - self._last_stamp > ODOMETRY_GAP:
            self._end(MotionState.FAILED, f"odometry gap of {event.stamp - self._last_stamp:.2f} s")
            return
        pose = pose_of(event.message, self._unwrap)
        last, seen = self._last_stamp, self._last_seen
        if seen is not None and last is not None and self._jumped(seen, pose, event.stamp - last):
            self._end(MotionState.FAILED, (
                f"the pose jumped {math.hypot(pose.x - seen.x, pose.y - seen.y):.3f} m, "
                f"{pose.theta - seen.theta:+.3f} rad in {event.stamp - last:.3f} s "
                "(odometry reset?)"))
            return
        self._last_stamp, self._last_seen = event.stamp, pose
        twist = motion.step(pose, event.stamp)
        if not motion.running:
            self._finish(motion)
            return
        self.controller.motion = self.summary()  # progress rides on the next odometry
        try:  # the next poll sends it: one command per status answer, at the poll rate
            self.controller.hold(MOTION, twist.linear, twist.angular)
        except (CommandRefused, LinkClosed) as exc:
            self._end(MotionState.FAILED, str(exc))

    @staticmethod
    def _jumped(before: Pose, after: Pose, dt: float) -> bool:
        """A step no robot makes in dt (twice the Pioneer's top speeds, plus slack)."""
        dt = max(0.0, dt)
        return (math.hypot(after.x - before.x, after.y - before.y)
                > 2 * HARDWARE_MAX_LINEAR * dt + JUMP_SLACK
                or abs(after.theta - before.theta) > 2 * HARDWARE_MAX_ANGULAR * dt + JUMP_SLACK)

    def _end(self, state: MotionState, reason: str) -> bool:
        motion = self.motion
        if motion is None or not motion.running:
            return False
        motion.end(state, reason, time.time())
        self._finish(motion)
        return True

    def _finish(self, motion: Motion) -> None:
        """The motion ended: its command goes (zero out if nobody else drives); tell everyone."""
        if self._watch is not None:
            self._watch.cancel()
            self._watch = None
        self.controller.release(MOTION)
        log.info("motion %s %s: %s", self.id, motion.state.value, motion.reason)
        self._announce()

    def _announce(self) -> None:
        self.controller.motion = self.summary()
        self.controller.state_changed()

    def _arm_watch(self) -> None:
        if self._watch is not None:
            self._watch.cancel()
        loop = asyncio.get_running_loop()
        self._watch = loop.call_later(WATCH_PERIOD, self._on_watch)

    def _on_watch(self) -> None:
        self._watch = None
        if self.motion is None or not self.motion.running or not self._check():
            return
        if time.monotonic() - self._last_pose > ODOMETRY_GAP:
            stalled = self.controller.link.stats.stalled  # a stall is a gap with a known cause
            self._end(MotionState.FAILED, "link stalled: the board stopped answering" if stalled
                      else f"no odometry for {ODOMETRY_GAP:g} s")
            return
        self._arm_watch()


def server_limits(settings: Settings) -> Limits:
    """The limits the arbiter enforces, which every motion plans within."""
    return Limits(settings.max_linear, settings.max_angular, settings.max_linear_accel,
                  settings.max_angular_accel)
