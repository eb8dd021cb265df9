"""What mode the firmware is in, inferred from our requests and its answers (it never says).

One table, `MODE_TABLE`: (mode believed, request, outcome) → (mode after, follow-up), like the
emulator's. The firmware answers by mode (firmware.md), so each answer narrows it down:

- Run_GetStatus / Run_SetVelocity answer Ok only in Run; NotAvailable means Config or
  Emergency. Config_* answer Ok (or 17–20) only in Config; NotAvailable means Run or
  Emergency. Together they decide, so when the mode is in doubt the tracker *probes*:
  first Run_SetVelocity(0, 0) (safe in every mode: in Run it is the zero we want anyway),
  and if that is NotAvailable, Config_LED with the last accepted LED values (`PROBE`,
  idempotent: in Config it stores what is already there): Ok → Config, NotAvailable →
  Emergency.
- GetStatus or SetVelocity answering NotAvailable while we believed Run means the firmware
  left Run by itself: its watchdog (Emergency), a reset (Config), or the user button's long
  press, which enters Config *with the motors still driving and no watchdog* (firmware.md,
  item 13). Only Emergency_Begin stops that, so it goes out at once (`EMERGENCY_STOP`).
- A mode-changing request that got no answer leaves the mode unknown (it may or may not
  have run) until a probe decides; the state says "unknown" rather than guess.
- After ModeChange_Run or Emergency_End succeeds the setpoints are still the old ones
  (firmware.md), so the follow-up is SetVelocity(0, 0); after Emergency_End it also tells
  whether the remembered mode was Run (Ok) or Config (NotAvailable).
- Config_* NotAvailable while we believed Config cannot tell Run from Emergency: probe.
"""

from __future__ import annotations

from enum import Enum, StrEnum

from p3dx_web.core.types import RobotMode
from protocol import MessageType, Response, Result

__all__ = ["CONFIG_TYPES", "MODE_TABLE", "STATUS_TYPES", "Followup", "ModeTracker",
           "Outcome", "RobotMode", "Sent"]

CONFIG_TYPES = frozenset(
    {MessageType.Config_Robot, MessageType.Config_PID, MessageType.Config_LED}
)
STATUS_TYPES = frozenset({MessageType.Run_GetStatus, MessageType.Run_SetVelocity})
_CONFIG_REJECTIONS = frozenset(range(17, 21))


class Followup(Enum):
    """What the link must send next, before anything else, to keep the mode known and safe."""

    NONE = 0
    ZERO_VELOCITY = 1
    PROBE_CONFIG = 2
    APPLY_PROFILE = 3
    """The board was just seen in Config: the link pushes its profile if one is pending."""
    EMERGENCY_STOP = 4
    """The board left Run by itself: Emergency_Begin now, and latch."""


class Sent(StrEnum):
    """A request as the table knows it (the three Config_* are one; the probe is its own)."""

    GET_STATUS = "get_status"
    SET_VELOCITY = "set_velocity"
    CONFIG = "config"
    PROBE = "probe"
    """The Config_LED the tracker asked for to tell Config from Emergency."""
    TO_RUN = "mode_change_run"
    TO_CONFIG = "mode_change_config"
    EMERGENCY_BEGIN = "emergency_begin"
    EMERGENCY_END = "emergency_end"


class Outcome(StrEnum):
    """What came back."""

    OK = "ok"
    REFUSED = "not_available"
    REJECTED = "config_rejected"
    """A Config_* refused for its values (17–20): it was in Config."""
    LOST = "no_answer"
    OTHER = "other"
    """A UART/CRC error and the like: the firmware did nothing."""


_SENT = {MessageType.Run_GetStatus: Sent.GET_STATUS, MessageType.Run_SetVelocity:
         Sent.SET_VELOCITY, MessageType.ModeChange_Run: Sent.TO_RUN,
         MessageType.ModeChange_Config: Sent.TO_CONFIG,
         MessageType.Emergency_Begin: Sent.EMERGENCY_BEGIN,
         MessageType.Emergency_End: Sent.EMERGENCY_END,
         **{kind: Sent.CONFIG for kind in CONFIG_TYPES}}

M = RobotMode
F = Followup
_ALL = tuple(RobotMode)


def _rows() -> dict[tuple[RobotMode, Sent, Outcome], tuple[RobotMode, Followup]]:
    table: dict[tuple[RobotMode, Sent, Outcome], tuple[RobotMode, Followup]] = {}
    for m in _ALL:
        for sent in Sent:
            table[m, sent, Outcome.OTHER] = (m, F.NONE)  # the firmware did nothing
            table[m, sent, Outcome.REJECTED] = (m, F.NONE)
        # Status: Ok only in Run. An unexpected GetStatus Ok (a button took it out of
        # Emergency with the motors at the old setpoint) is zeroed at once.
        table[m, Sent.GET_STATUS, Outcome.OK] = (M.RUN, F.NONE if m is M.RUN else F.ZERO_VELOCITY)
        table[m, Sent.SET_VELOCITY, Outcome.OK] = (M.RUN, F.NONE)
        refused = {M.RUN: (M.UNKNOWN, F.EMERGENCY_STOP), M.UNKNOWN: (M.UNKNOWN, F.PROBE_CONFIG),
                   M.CONFIG: (M.CONFIG, F.NONE), M.EMERGENCY: (M.EMERGENCY, F.NONE)}[m]
        for sent in (Sent.GET_STATUS, Sent.SET_VELOCITY):
            table[m, sent, Outcome.REFUSED] = refused
            table[m, sent, Outcome.LOST] = (m, F.NONE)
        # Config_*: Ok (or a value rejection) only in Config; the first sight asks for the
        # profile. NotAvailable: Run or Emergency; the probe's NotAvailable means Emergency.
        seen_config = (M.CONFIG, F.NONE if m is M.CONFIG else F.APPLY_PROFILE)
        for sent in (Sent.CONFIG, Sent.PROBE):
            table[m, sent, Outcome.OK] = table[m, sent, Outcome.REJECTED] = seen_config
            table[m, sent, Outcome.LOST] = (m, F.NONE)
        table[m, Sent.CONFIG, Outcome.REFUSED] = ((M.UNKNOWN, F.ZERO_VELOCITY) if m is M.CONFIG
                                                  else (m, F.NONE))
        table[m, Sent.PROBE, Outcome.REFUSED] = (M.EMERGENCY, F.NONE)
        # Mode changes: lost → unknown, probe with the zero.
        table[m, Sent.TO_RUN, Outcome.OK] = (M.RUN, F.ZERO_VELOCITY)
        table[m, Sent.TO_RUN, Outcome.REFUSED] = ((m, F.NONE) if m is M.RUN
                                                  else (M.UNKNOWN, F.ZERO_VELOCITY))
        table[m, Sent.TO_CONFIG, Outcome.OK] = (M.CONFIG, F.NONE)
        table[m, Sent.TO_CONFIG, Outcome.REFUSED] = ((m, F.NONE) if m is M.CONFIG
                                                     else (M.UNKNOWN, F.ZERO_VELOCITY))
        # Emergency_Begin: Ok, or NotAvailable (already in Emergency).
        table[m, Sent.EMERGENCY_BEGIN, Outcome.OK] = (M.EMERGENCY, F.NONE)
        table[m, Sent.EMERGENCY_BEGIN, Outcome.REFUSED] = (M.EMERGENCY, F.NONE)
        # Emergency_End: Ok → the remembered mode, NotAvailable → it was not in Emergency;
        # either way the zero probe decides (and zeroes the setpoints in Run).
        table[m, Sent.EMERGENCY_END, Outcome.OK] = (M.UNKNOWN, F.ZERO_VELOCITY)
        table[m, Sent.EMERGENCY_END, Outcome.REFUSED] = (M.UNKNOWN, F.ZERO_VELOCITY)
        for sent in (Sent.TO_RUN, Sent.TO_CONFIG, Sent.EMERGENCY_BEGIN, Sent.EMERGENCY_END):
            table[m, sent, Outcome.LOST] = (M.UNKNOWN, F.ZERO_VELOCITY)
    return table


MODE_TABLE = _rows()
"""(mode believed, request, outcome) → (mode after, follow-up): the whole inference."""


def outcome_of(sent: Sent, response: Response | None) -> Outcome:
    """The table's outcome for one answer (None: no answer)."""
    if response is None:
        return Outcome.LOST
    result = int(response.result)
    if result == Result.Ok:
        return Outcome.OK
    if result == Result.Error_Command_NotAvailable:
        return Outcome.REFUSED
    if result in _CONFIG_REJECTIONS and sent in (Sent.CONFIG, Sent.PROBE):
        return Outcome.REJECTED
    return Outcome.OTHER


class ModeTracker:
    """The mode inference: `MODE_TABLE` looked up per answer (pure; fed on the link thread)."""

    def __init__(self) -> None:
        self.mode = RobotMode.UNKNOWN
        self._probing_config = False

    def reset(self) -> None:
        """The link went down or came up: nothing is known."""
        self.mode = RobotMode.UNKNOWN
        self._probing_config = False

    def sent_as(self, kind: MessageType) -> Sent | None:
        """The table's name of a request (the probe while one is awaited)."""
        sent = _SENT.get(kind)
        if sent is Sent.CONFIG and kind is MessageType.Config_LED and self._probing_config:
            return Sent.PROBE
        return sent

    def observe(self, kind: MessageType, response: Response | None) -> Followup:
        """Update the mode from one transaction (response None: no answer); say what follows."""
        sent = self.sent_as(kind)
        self._probing_config = False
        if sent is None:
            return Followup.NONE
        self.mode, followup = MODE_TABLE[self.mode, sent, outcome_of(sent, response)]
        self._probing_config = followup is Followup.PROBE_CONFIG
        return followup
