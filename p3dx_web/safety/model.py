"""`BoardModel`: everything the server knows about the board, in one pure object.

Owned by the link thread (it is the link's `Supervisor`) and fed every exchange — what went
out, what came back, follow-ups included — and every link event. It holds the inferred mode
(`mode.py`'s table), the e-stop latch with its source and generation, the standing `Hazard`,
the setpoint the board holds, the configuration in force and whether the wheels follow;
`blocker()` is the one answer to "may anything drive now". Its rules, on top of the table
(docs/STATE.md draws them):

- any Emergency the server did not ask for is latched by the server (source `firmware`);
- a board that leaves Emergency by itself while latched is stopped again at once (zero
  first if it is in Run);
- a board that left Run by itself, or was out of sight while not in Config, and is then seen
  in Config may be driving there (the user button's long press): Emergency_Begin, and the
  latch holds until the operator says the board was reset;
- the profile is pushed whenever the board is seen in Config, unlatched and safe;
- a known reset (power cycle, a `board_reset` release, found in Config after a loss, a board
  needing a reset seen in Config) puts the firmware's power-up configuration in force.
The latch may be set from any thread (`latch`); everything else runs on the link thread.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Protocol

from p3dx_web.core.logs import RepeatLimiter
from p3dx_web.core.types import RobotMode
from p3dx_web.link.supervisor import Transact, send_retrying
from p3dx_web.safety import hazards
from p3dx_web.safety.hazards import Blocker, Hazard
from p3dx_web.safety.knowledge import BoardState, ConfigInForce, Setpoint, WheelWatch
from p3dx_web.safety.mode import Followup, ModeTracker
from protocol import (
    DEFAULT_LED,
    ConfigLed,
    ConfigPid,
    ConfigRobot,
    EmergencyBegin,
    MessageType,
    Request,
    Response,
    Result,
    RunGetStatus,
    RunSetVelocity,
)

log = logging.getLogger("p3dx_web.safety.model")
CONFIG_KINDS: dict[type, str] = {ConfigRobot: "robot", ConfigPid: "pid", ConfigLed: "led"}
M = RobotMode


class ModelListener(Protocol):
    """What the model tells its owner (from the link thread; each call must be quick)."""

    def on_latch(self, latched: bool, by: str, hazard: Hazard | None) -> None:
        """The latch changed (or its hazard did); by: who latched or released."""

    def on_notice(self, kind: str, message: str) -> None:
        """Something the operator must be told (`board_needs_reset`, `wheels_do_not_follow`)."""

    def on_changed(self) -> None:
        """Something shown changed without a mode change (the wheels, the config in force)."""


@dataclass(frozen=True, slots=True)
class Latch:
    """The e-stop latch: whether set, by whom, and how many latches so far."""

    latched: bool = False
    source: str | None = None
    generation: int = 0


class BoardModel:
    """What the server knows about the board; the link's `Supervisor`."""

    def __init__(self, profile: Iterable[Request] = (), *,
                 clock: Callable[[], float] = time.monotonic,
                 listener: ModelListener | None = None) -> None:
        self.tracker = ModeTracker()
        self.profile = list(profile)
        self.profile_pending = False
        """The profile is to be pushed when the board is next seen in Config."""
        self.probe_led = DEFAULT_LED
        """The Config probe: the last accepted Config_LED."""
        self.listener = listener
        self.connected = False
        self.latch = Latch()
        self.hazard: Hazard | None = None
        self.setpoint = Setpoint()
        self.config = ConfigInForce()
        self.wheels = WheelWatch()
        self.left_run = False
        """The board left Run by itself (or was out of sight outside Config) and is not known
        to be reset since: found in Config it may be driving there."""
        self._clock = clock
        self._lock = threading.Lock()
        self._release_of: int | None = None
        self._mode_lost: RobotMode | None = None
        self._learned_once = False
        self._first = False
        self._zero_after_event = False
        self._emergency_polls = 0
        self._stop_owed = False
        self._repeats = RepeatLimiter(log)

    @property
    def mode(self) -> RobotMode:
        """The board's mode as inferred so far (unknown while the link is down)."""
        return self.tracker.mode if self.connected else M.UNKNOWN

    # ---- the one rule ----

    def blocker(self) -> Blocker | None:
        """Why nothing may drive now (None: it may)."""
        if not self.connected:
            return Blocker(hazards.LINK_DOWN, "the serial link to the board is down")
        hazard = self.hazard
        if hazard is not None and hazard.needs_reset:
            return Blocker(hazards.NEEDS_RESET, hazard.message)
        if self.latch.latched:
            return Blocker(hazards.ESTOP_LATCHED, "the emergency stop is latched; release it first")
        if self.tracker.mode is not M.RUN:
            return Blocker(hazards.NOT_RUN, f"velocity needs Run mode; the robot is in "
                                            f"{self.tracker.mode.value}")
        return None

    def warnings(self) -> list[str]:
        """What the operator must know before expecting the robot to move."""
        out = [self.hazard.message] if self.hazard is not None else []
        if self.setpoint.moving and self.tracker.mode is not M.RUN:
            out.append(hazards.setpoint_held(self.setpoint.linear, self.setpoint.angular))
        if self.wheels.follow is False:
            out.append(hazards.WHEELS_DO_NOT_FOLLOW)
        configured = self.config.configured
        if configured is False:
            out.append(hazards.POWER_UP_GAINS)
        elif configured is None:
            out.append(hazards.UNKNOWN_GAINS)
        return out

    def drive_warning(self) -> str | None:
        """What a velocity answer warns of: the wheels not following, else the gains."""
        if self.wheels.follow is False:
            return hazards.WHEELS_DO_NOT_FOLLOW
        configured = self.config.configured
        if configured is None:
            return hazards.UNKNOWN_GAINS
        return None if configured else hazards.POWER_UP_GAINS

    def snapshot(self) -> BoardState:
        """Everything above, frozen (any thread)."""
        latch = self.latch
        return BoardState(self.connected, self.mode, latch.latched, latch.source,
                          latch.generation, self.hazard, self.setpoint,
                          dict(self.config.origin), self.config.configured, self.wheels.follow,
                          self.blocker(), tuple(self.warnings()))

    # ---- from above ----

    def latch_by(self, source: str) -> int:
        """Latch the e-stop for source (any thread); the new generation."""
        with self._lock:
            self.latch = Latch(True, source, self.latch.generation + 1)
            return self.latch.generation

    def arm_release(self) -> int:
        """The next Emergency_End answered releases the latch, unless a newer latch comes."""
        with self._lock:
            self._release_of = self.latch.generation
            return self._release_of

    def board_was_reset(self) -> None:
        """(link thread) The operator says the board was reset."""
        self.left_run = False
        if self.hazard is not None and self.hazard.may_drive:
            self.hazard = None
        self._known_reset()
        log.warning("the operator says the board was reset")

    def powered_up(self) -> None:
        """(link thread) The board was just power-cycled: healthy, power-up configuration."""
        self.left_run = False
        if self.hazard is not None and self.hazard.needs_reset:
            self.hazard = None
        self._known_reset()

    # ---- the link's side (Supervisor) ----

    def relearn(self, *, after_action: bool) -> list[Request]:
        """Forget the mode; e-stop first if latched, then the zero probe."""
        lost_in = self._mode_lost if self._mode_lost is not None else self.tracker.mode
        self._first = not self._learned_once
        if not self._first and not after_action and lost_in is not M.CONFIG:
            self.left_run = True
        self.connected = True
        self.tracker.reset()
        self.wheels.clear()
        self.profile_pending = bool(self.profile)
        return [*([EmergencyBegin()] if self.latch.latched else []), RunSetVelocity(0.0, 0.0)]

    def learned(self) -> None:
        """The re-learning went out."""
        if self._first and self.tracker.mode is M.EMERGENCY:
            self.left_run = True  # no history: it may have left Run into Config before
        self._mode_lost, self._learned_once, self._first = None, True, False

    def link_lost(self) -> None:
        """The port went down: nothing is known of the mode until it is back."""
        if self.connected and self._mode_lost is None:
            self._mode_lost = self.tracker.mode
        self.connected = False
        self.tracker.reset()
        self.wheels.clear()

    def unsolicited(self) -> None:
        """A UART error stops the motors for one tick only: zero after the next exchange."""
        self._zero_after_event = True

    def vetoes(self, request: Request) -> str | None:
        """An Emergency_End queued before the board was found able to drive in Config (a
        probe answered while it waited) would restart its motors there: not sent."""
        if request.type is MessageType.Emergency_End:
            hazard = self.hazard
            if hazard is not None and hazard.may_drive:
                with self._lock:
                    self._release_of = None
                return hazard.message
        return None

    def velocity_allowed(self) -> bool:
        """The link's velocity slot follows the one rule."""
        return self.blocker() is None

    def poll_request(self) -> Request | None:
        """Outside Run: the zero probe (unknown), the Config probe every other Emergency poll
        (a button leaves Emergency without a word on the wire), or a status."""
        mode = self.tracker.mode
        if mode is M.UNKNOWN:
            return RunSetVelocity(0.0, 0.0)
        if mode is M.EMERGENCY:
            self._emergency_polls += 1
            if self._emergency_polls % 2:
                return self.probe_led
        if mode is M.RUN:
            return None
        return RunGetStatus()

    def after(self, request: Request, answer: Response | None, transact: Transact) -> None:
        """Learn from one exchange, then send whatever it calls for."""
        released = stale = False
        if request.type is MessageType.Emergency_End and answer is not None:
            with self._lock:
                if self._release_of is not None and self._release_of == self.latch.generation:
                    self.latch, released = Latch(False, None, self.latch.generation), True
                stale, self._release_of = not released, None
            if released:
                if self.hazard is not None and not self.hazard.needs_reset:
                    self.hazard = None
                self._tell_latch(False, "release")
        self._learn(request, answer)
        before = self.tracker.mode
        send = self._sender(transact)
        self._run(self.tracker.observe(request.type, answer), send)
        self._guard(before, released, send, stale=stale)
        if self._zero_after_event and self.tracker.mode is M.RUN:
            self._run(Followup.ZERO_VELOCITY, send)
        self._zero_after_event = False

    # ---- internals ----

    def _sender(self, transact: Transact) -> Transact:
        def send(request: Request) -> Response | None:
            answer = transact(request)
            self._learn(request, answer)
            return answer
        return send

    def _guard(self, before: RobotMode, released: bool, send: Transact, *,
               stale: bool = False) -> None:
        """The rules on top of the table, after one exchange and its follow-ups (stale: our
        own release, overtaken by a newer latch, which stands)."""
        mode = self.tracker.mode
        if self.left_run and mode is M.CONFIG and (released or stale or before is not M.CONFIG):
            # Found in Config while it may be driving there: stop it before anything else.
            # An Emergency_End answered NotAvailable proves nothing: a long press out of
            # Emergency into Config answers it just like a reset.
            if not released and before is M.UNKNOWN and not self._first:
                self.config.reset()  # found in Config after a loss: a reset, or a long press
                self._changed()
            self._latch_board(Hazard.MAY_DRIVE_IN_CONFIG if released or stale else
                              Hazard.LEFT_EMERGENCY_INTO_CONFIG if before is M.EMERGENCY else
                              Hazard.FOUND_IN_CONFIG, send)
        elif stale and self.latch.latched and mode is not M.EMERGENCY:
            self._stop(send)
        elif self.latch.latched and before is M.EMERGENCY and mode in (M.RUN, M.CONFIG) \
                and not released:
            self._latch_board(Hazard.LEFT_EMERGENCY_WHILE_LATCHED, send)  # (Run: zeroed)
        elif self.latch.latched and self._stop_owed and mode in (M.RUN, M.CONFIG):
            self._stop(send)  # an Emergency_Begin that did not take: again, every exchange
        elif mode is M.EMERGENCY and not self.latch.latched:
            self._latch_board(Hazard.UNREQUESTED_EMERGENCY, None)
        mode = self.tracker.mode
        if mode is M.EMERGENCY or not self.latch.latched:
            self._stop_owed = False
        if mode is M.RUN:
            self.left_run = False
            if self.hazard is not None and self.hazard.may_drive:
                self.hazard = None
        if mode is M.CONFIG and before is not M.CONFIG and not self.left_run \
                and self.hazard is not None and self.hazard.needs_reset \
                and not self.hazard.may_drive:
            self.hazard = None  # a board with its motors off never reaches Config: a reset
            self._known_reset()
        if mode is not M.RUN:
            self.wheels.clear()
        if self.profile_pending and mode is M.CONFIG and not self.left_run \
                and not self.latch.latched:
            self._push_profile(send)  # a push that lost an answer is tried again

    def _run(self, followup: Followup, send: Transact) -> None:
        """Send followup and the ones its answers call for (a chain of at most a few)."""
        for _ in range(8):  # a probe chain is at most zero → LED → profile
            if followup is Followup.NONE:
                return
            if followup is Followup.APPLY_PROFILE:
                return  # `_guard` pushes it once the board is known safe in Config
            if followup is Followup.EMERGENCY_STOP:
                self.left_run = True
                self._latch_board(Hazard.LEFT_RUN, send)
                return
            probe: Request = (RunSetVelocity(0.0, 0.0) if followup is Followup.ZERO_VELOCITY
                              else self.probe_led)
            followup = self.tracker.observe(probe.type, send(probe))

    def _latch_board(self, hazard: Hazard, send: Transact | None) -> None:
        """The server latches for the board (source `firmware`); Emergency_Begin if send."""
        log.error("%s", hazard.message)
        with self._lock:
            self.latch = Latch(True, "firmware", self.latch.generation + 1)
        self._set_hazard(hazard)
        self._tell_latch(True, "firmware")
        if send is not None:
            self._stop(send, hazard)

    def _stop(self, send: Transact, hazard: Hazard | None = None) -> None:
        """Zero (in Run, if it holds a setpoint), then Emergency_Begin."""
        if self.tracker.mode is M.RUN and self.setpoint.moving:
            self.tracker.observe(MessageType.Run_SetVelocity, send(RunSetVelocity(0.0, 0.0)))
        answer = send_retrying(EmergencyBegin(), send)
        if hazard is Hazard.LEFT_RUN and answer is not None and answer.result == Result.Ok:
            # Emergency_Begin only works outside Emergency, and Run was ruled out: it was in
            # Config (the long press), so a release would restart its motors there.
            self._set_hazard(Hazard.LONG_PRESS_IN_CONFIG)
            self._tell_latch(True, "firmware")
        self._run(self.tracker.observe(MessageType.Emergency_Begin, answer), send)

    def _set_hazard(self, hazard: Hazard) -> None:
        standing = self.hazard
        if standing is None or hazard.needs_reset or not standing.needs_reset:
            self.hazard = hazard

    def _learn(self, request: Request, answer: Response | None) -> None:
        """What one exchange says beyond the mode: setpoint, configuration, hazards, wheels."""
        if request.type is MessageType.Emergency_Begin:
            # lost, or a UART error: the board did nothing (NotAvailable: already in Emergency)
            self._stop_owed = answer is None or answer.result not in (
                Result.Ok, Result.Error_Command_NotAvailable)
        if isinstance(request, RunSetVelocity):
            if answer is not None and answer.result == Result.Ok:
                self.setpoint = Setpoint.of(request.linear, request.angular)
            elif answer is None and (request.linear or request.angular):
                self.setpoint = Setpoint.of(request.linear, request.angular)  # may hold it
        if answer is None:
            return
        result = int(answer.result)
        kind = CONFIG_KINDS.get(type(request))
        if kind is not None and result == Result.Ok:
            self.config.accept(kind, request)  # type: ignore[arg-type]
            if isinstance(request, ConfigLed):
                self.probe_led = request
        elif request.type is MessageType.ModeChange_Config and result == Result.Error_Hal:
            self._needs_reset(Hazard.MOTORS_OFF_AFTER_CONFIG)
        elif request.type is MessageType.ModeChange_Run and result == Result.Error_Hal:
            self._needs_reset(Hazard.RUN_UNREACHABLE_HAL)
        elif request.type is MessageType.ModeChange_Run and \
                result == Result.Error_InvalidArguments:
            self._needs_reset(Hazard.RUN_UNREACHABLE_ARGS)
        status = request.type in (MessageType.Run_GetStatus, MessageType.Run_SetVelocity)
        if result == Result.Ok and status and self.wheels.observe(
                self.setpoint, answer.velocity_linear, answer.velocity_angular, self._clock()):
            if self.wheels.follow is False:
                self._notice("wheels_do_not_follow", hazards.WHEELS_DO_NOT_FOLLOW)
            self._changed()

    def _needs_reset(self, hazard: Hazard) -> None:
        if self.hazard is hazard:
            return
        log.error("%s", hazard.message)
        self._set_hazard(hazard)
        self._notice("board_needs_reset", hazard.message)

    def _known_reset(self) -> None:
        self.config.reset()
        self.setpoint = Setpoint.of(0.0, 0.0)
        self.profile_pending = bool(self.profile)
        self._changed()

    def _push_profile(self, send: Transact) -> None:
        answers = [(r, send(r)) for r in self.profile]
        for request, answer in answers:
            self.tracker.observe(request.type, answer)
        self.profile_pending = any(a is None or a.result != Result.Ok for _, a in answers)
        results = ", ".join(f"{r.type.name} {Result(a.result).name if a else 'lost'}"
                            for r, a in answers)
        if self.profile_pending:
            self._repeats.log(logging.WARNING, "profile", "profile not accepted (%s): trying "
                              "again while the board is in Config", results)
        else:
            self._repeats.forget("profile")
            log.info("profile pushed: %s", results)

    def _tell_latch(self, latched: bool, by: str) -> None:
        if self.listener is not None:
            self.listener.on_latch(latched, by, self.hazard)

    def _notice(self, kind: str, message: str) -> None:
        if self.listener is not None:
            self.listener.on_notice(kind, message)

    def _changed(self) -> None:
        if self.listener is not None:
            self.listener.on_changed()
