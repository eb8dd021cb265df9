"""What the stock firmware cannot survive, and the server's guard (firmware.md, "What the
code really does"): no Run → Config, a board left needing a reset, gains that cannot drive.

`Settings.firmware` says which board is on the line: "stock" (upstream 1d7d1ae, the default)
or "fixed" (a board whose Run → Config works). Bad LED voltages and ticks ≥ 2^31 are refused
by the schemas; this module covers what depends on the board's state.
"""

from __future__ import annotations

from dataclasses import dataclass

from p3dx_web.safety.mode import RobotMode
from protocol import DEFAULT_PID, ConfigPid, MessageType, Request, Response, Result

RUN_TO_CONFIG_REFUSED = (
    "not sent: this firmware cannot leave Run without a reset (its ModeChange_Config fails "
    "with Error_Hal and leaves the motors off until the board is reset). Configure before "
    "Run, or power-cycle the board (its reset button; in the demo, POST /api/demo/power-cycle)"
    "; for a firmware with this fixed, start the server with --firmware fixed.")
UNKNOWN_TO_CONFIG_REFUSED = (
    "not sent: the board's mode is not known yet, and on this firmware ModeChange_Config in "
    "Run leaves the motors off until a reset; try again once the mode is known.")
MOTORS_OFF_AFTER_CONFIG = (
    "ModeChange_Config failed in Run (Error_Hal): on this firmware the motors and encoders are "
    "now off until the board is reset (power-cycle it); velocity commands are refused until then.")
RUN_UNREACHABLE = (
    "ModeChange_Run failed ({result}): the firmware cannot enter Run again until the board "
    "is reset (power-cycle it).")
DEFAULT_GAINS = (
    "not configured to move: the PID gains in force are the firmware's power-up defaults "
    "(0.1), which do not move the robot; set gains (PUT /api/config/pid or --profile) in "
    "Config, before Run.")
UNKNOWN_GAINS = (
    "the PID gains in force are unknown (the server has not configured this board since it "
    "found it); if they are the power-up defaults the robot will not move.")


def mode_change_refusal(firmware: str, target: str, mode: RobotMode) -> str | None:
    """Why the server will not send a mode change to target now (None: send it)."""
    if firmware == "fixed" or target != "config":
        return None
    if mode is RobotMode.RUN:
        return RUN_TO_CONFIG_REFUSED
    if mode is RobotMode.UNKNOWN:
        return UNKNOWN_TO_CONFIG_REFUSED
    return None


@dataclass
class BoardHealth:
    """Whether the board needs a reset, and whether its gains can move it (as far as known)."""

    needs_reset: str | None = None
    """Why the motors are off or Run is unreachable until a reset; None when healthy."""
    pid: ConfigPid | None = None
    """The PID gains known to be in force; None when unknown."""

    def observe(self, request: Request, answer: Response) -> str | None:
        """Note one answered request; return a new needs-reset reason when one arises."""
        result = int(answer.result)
        reason: str | None = None
        if request.type is MessageType.ModeChange_Config and result == Result.Error_Hal:
            reason = MOTORS_OFF_AFTER_CONFIG
        elif request.type is MessageType.ModeChange_Run and result in (
                Result.Error_InvalidArguments, Result.Error_Hal):
            reason = RUN_UNREACHABLE.format(result=Result(result).name)
        elif request.type is MessageType.Config_PID and result == Result.Ok:
            assert isinstance(request, ConfigPid)
            self.pid = request
        if reason is not None and reason != self.needs_reset:
            self.needs_reset = reason
            return reason
        return None

    def seen_in(self, mode: RobotMode, may_drive_in_config: bool) -> None:
        """A board with its motors off never reaches Config: seeing Config means a reset —
        unless it may be one the button's long press left driving there."""
        if mode is RobotMode.CONFIG and not may_drive_in_config:
            self.needs_reset = None

    def powered_up(self) -> None:
        """The board was just power-cycled (demo): healthy, power-up gains."""
        self.needs_reset = None
        self.pid = DEFAULT_PID

    def lost_track(self) -> None:
        """The server no longer knows what is on the board (a new link)."""
        self.pid = None

    @property
    def configured(self) -> bool | None:
        """False: the power-up gains (cannot move); None: unknown; True: other gains."""
        return None if self.pid is None else self.pid != DEFAULT_PID

    @property
    def warning(self) -> str | None:
        """What to tell the operator about the gains, None when they were set."""
        configured = self.configured
        return None if configured else (DEFAULT_GAINS if configured is False else UNKNOWN_GAINS)
