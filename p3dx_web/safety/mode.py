"""What mode the firmware is in, inferred from our requests and its answers (it never says).

The firmware answers by mode (firmware.md), so each answer narrows it down:

- Run_GetStatus / Run_SetVelocity answer Ok only in Run; NotAvailable means Config or
  Emergency. Config_* answer Ok (or 17–20) only in Config; NotAvailable means Run or
  Emergency. Together they decide, so when the mode is in doubt the tracker *probes*:
  first Run_SetVelocity(0, 0) (safe in every mode: in Run it is the zero we want anyway),
  and if that is NotAvailable, Config_LED with the last accepted LED values (idempotent:
  in Config it stores what is already there): Ok → Config, NotAvailable → Emergency.
- GetStatus or SetVelocity answering NotAvailable while we believed Run means the firmware
  left Run by itself: its watchdog (Emergency), a reset (Config), or the user button's long
  press, which enters Config *with the motors still driving and no watchdog* (firmware.md,
  item 13). Only Emergency_Begin stops that, so it goes out at once (`EMERGENCY_STOP`); the
  link latches the e-stop and the operator releases it when the robot is safe.
- A mode-changing request that got no answer leaves the mode unknown (it may or may not
  have run) until a probe decides; the state says "unknown" rather than guess.
- After ModeChange_Run or Emergency_End succeeds the setpoints are still the old ones
  (firmware.md), so the follow-up is SetVelocity(0, 0); after Emergency_End it also tells
  whether the remembered mode was Run (Ok) or Config (NotAvailable).
- Config_* NotAvailable while we believed Config cannot tell Run from Emergency: probe.
  A button press in Config is invisible until something is refused.
"""

from __future__ import annotations

from enum import Enum, StrEnum

from protocol import MessageType, Response, Result

CONFIG_TYPES = frozenset(
    {MessageType.Config_Robot, MessageType.Config_PID, MessageType.Config_LED}
)
STATUS_TYPES = frozenset({MessageType.Run_GetStatus, MessageType.Run_SetVelocity})
MODE_CHANGING = frozenset(
    {
        MessageType.ModeChange_Config,
        MessageType.ModeChange_Run,
        MessageType.Emergency_Begin,
        MessageType.Emergency_End,
    }
)
_CONFIG_REJECTIONS = frozenset(range(17, 21))


class RobotMode(StrEnum):
    """The firmware's mode as the server knows it."""

    CONFIG = "config"
    RUN = "run"
    EMERGENCY = "emergency"
    UNKNOWN = "unknown"


class Followup(Enum):
    """What the link must send next, before anything else, to keep the mode known and safe."""

    NONE = 0
    ZERO_VELOCITY = 1
    PROBE_CONFIG = 2
    APPLY_PROFILE = 3
    """The board was just seen in Config: the link pushes its profile if one is pending."""
    EMERGENCY_STOP = 4
    """The board left Run by itself: Emergency_Begin now, and latch."""


class ModeTracker:
    """The mode inference as one table-like `observe` (pure; the link calls it per answer)."""

    def __init__(self) -> None:
        self.mode = RobotMode.UNKNOWN
        self._probing_config = False

    def reset(self) -> None:
        """The link went down or came up: nothing is known."""
        self.mode = RobotMode.UNKNOWN
        self._probing_config = False

    def observe(self, kind: MessageType, response: Response | None) -> Followup:
        """Update the mode from one transaction (response None: no answer); say what follows."""
        probing, self._probing_config = self._probing_config, False
        if response is None:
            if kind in MODE_CHANGING:
                self.mode = RobotMode.UNKNOWN
                return Followup.ZERO_VELOCITY
            return Followup.NONE
        result = int(response.result)
        ok = result == Result.Ok
        refused = result == Result.Error_Command_NotAvailable
        if not (ok or refused or result in _CONFIG_REJECTIONS):
            return Followup.NONE  # a UART/CRC error: the firmware did nothing
        if kind in STATUS_TYPES:
            if ok:
                was_run, self.mode = self.mode is RobotMode.RUN, RobotMode.RUN
                # A status Ok we did not expect (the button's long press left Emergency with
                # the motors restarted at the old setpoint): zero it at once.
                if not was_run and kind is MessageType.Run_GetStatus:
                    return Followup.ZERO_VELOCITY
                return Followup.NONE
            if self.mode is RobotMode.RUN:
                self.mode = RobotMode.UNKNOWN
                return Followup.EMERGENCY_STOP
            if self.mode is RobotMode.UNKNOWN:
                return self._probe()
            return Followup.NONE
        if kind in CONFIG_TYPES:
            if ok or result in _CONFIG_REJECTIONS:
                learned = self.mode is not RobotMode.CONFIG
                self.mode = RobotMode.CONFIG
                return Followup.APPLY_PROFILE if learned else Followup.NONE
            if probing:
                self.mode = RobotMode.EMERGENCY
                return Followup.NONE
            if self.mode is RobotMode.CONFIG:
                self.mode = RobotMode.UNKNOWN
                return Followup.ZERO_VELOCITY
            return Followup.NONE
        return self._observe_mode_change(kind, ok)

    def _probe(self) -> Followup:
        self.mode = RobotMode.UNKNOWN
        self._probing_config = True
        return Followup.PROBE_CONFIG

    def _observe_mode_change(self, kind: MessageType, ok: bool) -> Followup:
        if kind is MessageType.ModeChange_Run:
            if ok:
                self.mode = RobotMode.RUN
                return Followup.ZERO_VELOCITY
            if self.mode is not RobotMode.RUN:
                self.mode = RobotMode.UNKNOWN
                return Followup.ZERO_VELOCITY
            return Followup.NONE
        if kind is MessageType.ModeChange_Config:
            if ok:
                self.mode = RobotMode.CONFIG
                return Followup.NONE
            if self.mode is not RobotMode.CONFIG:
                self.mode = RobotMode.UNKNOWN
                return Followup.ZERO_VELOCITY
            return Followup.NONE
        if kind is MessageType.Emergency_Begin:
            self.mode = RobotMode.EMERGENCY  # Ok, or NotAvailable: already in Emergency
            return Followup.NONE
        # Emergency_End: Ok → back in the remembered mode; NotAvailable → it was not in
        # Emergency. Either way the zero probe decides (and zeroes the setpoints in Run).
        self.mode = RobotMode.UNKNOWN
        return Followup.ZERO_VELOCITY
