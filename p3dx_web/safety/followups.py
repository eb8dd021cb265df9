"""`Followups`: what the link sends right after an answer, before anything else, so that the
mode stays known and the robot safe (`mode.py` decides which; this module sends them).

The zero after entering Run or leaving Emergency, the Config probe, the profile (whenever the
board is next seen in Config with it pending, and again while a push lost an answer), and
Emergency_Begin when the board left Run by itself. An e-stop release that takes such a board
back to Config is stopped again at once: if the user button's long press was what left Run,
its motors restart at the last setpoint in Config, with no watchdog and nothing but Emergency
to stop them (firmware.md, item 13). So is such a board that the Config probe the link polls
with in Emergency finds in Config (a second long press). Neither can be told from a reset on
the wire: the operator says the board was reset when releasing (`forget_left_run`).
"""

from __future__ import annotations

import logging
from collections.abc import Callable

from p3dx_web.core.logs import RepeatLimiter
from p3dx_web.safety.mode import Followup, ModeTracker, RobotMode
from protocol import (
    DEFAULT_LED,
    EmergencyBegin,
    MessageType,
    Request,
    Response,
    Result,
    RunSetVelocity,
)

Transact = Callable[[Request], Response | None]
log = logging.getLogger("p3dx_web.link.robot_link")

LEFT_RUN = ("the board left Run by itself (its watchdog, a reset, or the user button's long "
            "press, which leaves the motors driving with no watchdog): Emergency_Begin sent "
            "and the e-stop latched")
MAY_DRIVE_IN_CONFIG = (
    "the release took the board back to Config, where its motors may be driving at the last "
    "setpoint (the button's long press) with no way to stop them but Emergency: Emergency_Begin "
    "sent again. Reset the board (power-cycle it), then release the e-stop saying so "
    "(`board_reset: true`).")
LEFT_EMERGENCY_INTO_CONFIG = (
    "the board left Emergency by itself into Config (the user button's long press, or a "
    "reset), where its motors may be driving at the last setpoint with no watchdog: "
    "Emergency_Begin sent again. Reset the board (power-cycle it), then release the e-stop "
    "saying so (`board_reset: true`).")
LONG_PRESS_IN_CONFIG = (
    "the board had left Run into Config (the user button's long press), where its motors "
    "drive at the last setpoint with no watchdog: Emergency_Begin stopped it. Reset the board "
    "(power-cycle it), then release the e-stop saying so (`board_reset: true`).")
FOUND_IN_CONFIG = (
    "the link lost sight of the board while it was not in Config, and found it in Config "
    "again (a reset, or the user button's long press, which leaves the motors driving with "
    "no watchdog): Emergency_Begin sent. Reset the board (power-cycle it), then release the "
    "e-stop saying so (`board_reset: true`).")
MAY_DRIVE_REASONS = frozenset({MAY_DRIVE_IN_CONFIG, LEFT_EMERGENCY_INTO_CONFIG,
                               FOUND_IN_CONFIG, LONG_PRESS_IN_CONFIG})
"""Latch reasons that hold until the board is known to be reset."""


def send_retrying(request: Request, transact: Transact) -> Response | None:
    """One transaction; an Emergency_Begin that drew no answer is sent twice more."""
    answer = transact(request)
    for _ in range(2 if isinstance(request, EmergencyBegin) and answer is None else 0):
        answer = answer or transact(request)
    return answer


class Followups:
    """The tracker's follow-ups, sent through the link's `transact` (link thread only)."""

    def __init__(self, tracker: ModeTracker, profile: list[Request],
                 on_latch: Callable[[str, bool], None]) -> None:
        self.tracker = tracker
        self.profile = profile
        self.profile_pending = False
        """The profile is to be pushed when the board is next seen in Config."""
        self.probe_led = DEFAULT_LED
        """The Config probe: the last accepted Config_LED (the link keeps it up to date)."""
        self.left_run_by_itself = False
        """The board left Run by itself (or the link lost sight of it outside Config), and is
        not known to be reset since: found in Config it may be driving there."""
        self._on_latch = on_latch
        self._repeats = RepeatLimiter(log)

    def after(self, request: Request, answer: Response | None, transact: Transact) -> None:
        """Learn from one exchange, then send whatever it calls for."""
        released = request.type is MessageType.Emergency_End and answer is not None
        before = self.tracker.mode
        self.run(self.tracker.observe(request.type, answer), transact)
        in_config = self.tracker.mode is RobotMode.CONFIG
        if self.left_run_by_itself and in_config and (released or before is not RobotMode.CONFIG):
            # Found in Config while it may be driving there: stop it before anything else
            # (the profile waits). An Emergency_End answered NotAvailable proves nothing: a
            # long press out of Emergency into Config answers it just like a reset.
            reason = (MAY_DRIVE_IN_CONFIG if released else
                      LEFT_EMERGENCY_INTO_CONFIG if before is RobotMode.EMERGENCY else
                      FOUND_IN_CONFIG)
            self._latch(reason, True, transact)
        if self.tracker.mode is RobotMode.RUN:
            self.left_run_by_itself = False
        if self.profile_pending and self.tracker.mode is RobotMode.CONFIG \
                and not self.left_run_by_itself:
            self._push_profile(transact)  # a push that lost an answer is tried again

    def run(self, followup: Followup, transact: Transact) -> None:
        """Send followup and the ones its answers call for (a chain of at most a few)."""
        for _ in range(8):  # a probe chain is at most zero → LED → profile
            if followup is Followup.NONE:
                return
            if followup is Followup.APPLY_PROFILE:
                if not self.left_run_by_itself:  # else it may drive: Emergency_Begin first
                    self._push_profile(transact)
                return
            if followup is Followup.EMERGENCY_STOP:
                self.left_run_by_itself = True
                self._latch(LEFT_RUN, False, transact)
                return
            probe: Request = (
                RunSetVelocity(0.0, 0.0) if followup is Followup.ZERO_VELOCITY else self.probe_led
            )
            followup = self.tracker.observe(probe.type, transact(probe))

    def forget_left_run(self) -> None:
        """The operator reset the board: it is no longer one that left Run by itself."""
        self.left_run_by_itself = False

    def _latch(self, reason: str, needs_reset: bool, transact: Transact) -> None:
        log.error("%s", reason)
        self._on_latch(reason, needs_reset)
        answer = send_retrying(EmergencyBegin(), transact)
        if reason == LEFT_RUN and answer is not None and answer.result == Result.Ok:
            # Emergency_Begin only works outside Emergency, and Run was ruled out: it was in
            # Config (the long press), so a release would restart its motors there.
            self._on_latch(LONG_PRESS_IN_CONFIG, True)
        self.run(self.tracker.observe(MessageType.Emergency_Begin, answer), transact)

    def _push_profile(self, transact: Transact) -> None:
        if not self.profile_pending:
            return
        answers = [(r, transact(r)) for r in self.profile]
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
