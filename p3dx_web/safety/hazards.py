"""What can stand in the way of driving, as values: `Hazard`, `Blocker`, the warnings' texts.

A `Hazard` is something the board did or may be doing that the operator must know about;
each member carries its message, whether only a reset of the board clears it, and whether
the board may be driving in Config (then an e-stop release waits for the operator to say
the board was reset). A `Blocker` is the one answer to "may anything drive now": a reason
code every surface sends as it is, and its message.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum


class Hazard(Enum):
    """What the board did by itself, or may be doing (firmware.md, "What the code really does")."""

    LEFT_RUN = (
        "left_run", False, False,
        "the board left Run by itself (its watchdog, a reset, or the user button's long "
        "press, which leaves the motors driving with no watchdog): Emergency_Begin sent and "
        "the e-stop latched")
    UNREQUESTED_EMERGENCY = (
        "unrequested_emergency", False, False,
        "the board is in Emergency without the server having asked (its watchdog after a link "
        "drop or stall, or its buttons): the server latched the e-stop; release it when the "
        "robot is safe")
    LEFT_EMERGENCY_WHILE_LATCHED = (
        "left_emergency_while_latched", False, False,
        "the board left Emergency by itself while the e-stop was latched (its user button): "
        "Emergency_Begin sent again at once")
    LONG_PRESS_IN_CONFIG = (
        "long_press_in_config", True, True,
        "the board had left Run into Config (the user button's long press), where its motors "
        "drive at the last setpoint with no watchdog: Emergency_Begin stopped it. Reset the "
        "board (power-cycle it), then release the e-stop saying so (`board_reset: true`).")
    MAY_DRIVE_IN_CONFIG = (
        "may_drive_in_config", True, True,
        "the release took the board back to Config, where its motors may be driving at the "
        "last setpoint (the button's long press) with no way to stop them but Emergency: "
        "Emergency_Begin sent again. Reset the board (power-cycle it), then release the "
        "e-stop saying so (`board_reset: true`).")
    LEFT_EMERGENCY_INTO_CONFIG = (
        "left_emergency_into_config", True, True,
        "the board left Emergency by itself into Config (the user button's long press, or a "
        "reset), where its motors may be driving at the last setpoint with no watchdog: "
        "Emergency_Begin sent again. Reset the board (power-cycle it), then release the "
        "e-stop saying so (`board_reset: true`).")
    FOUND_IN_CONFIG = (
        "found_in_config", True, True,
        "the link lost sight of the board while it was not in Config, and found it in Config "
        "again (a reset, or the user button's long press, which leaves the motors driving "
        "with no watchdog): Emergency_Begin sent. Reset the board (power-cycle it), then "
        "release the e-stop saying so (`board_reset: true`).")
    MOTORS_OFF_AFTER_CONFIG = (
        "motors_off_after_config", True, False,
        "ModeChange_Config failed in Run (Error_Hal): on this firmware the motors and encoders "
        "are now off until the board is reset (power-cycle it); velocity commands are refused "
        "until then.")
    RUN_UNREACHABLE_HAL = (
        "run_unreachable", True, False,
        "ModeChange_Run failed (Error_Hal): the firmware cannot enter Run again until the "
        "board is reset (power-cycle it).")
    RUN_UNREACHABLE_ARGS = (
        "run_unreachable_arguments", True, False,
        "ModeChange_Run failed (Error_InvalidArguments): the firmware cannot enter Run again "
        "until the board is reset (power-cycle it).")

    def __init__(self, code: str, needs_reset: bool, may_drive: bool, message: str) -> None:
        self.code = code
        self.needs_reset = needs_reset
        """Only a known reset of the board clears it."""
        self.may_drive = may_drive
        """The board may be driving in Config: a release needs the operator's `board_reset`."""
        self.message = message


@dataclass(frozen=True, slots=True)
class Blocker:
    """Why nothing may drive now: a reason code (sent as is) and its message."""

    code: str
    message: str

    def as_dict(self) -> dict[str, str]:
        """The API's form."""
        return {"code": self.code, "message": self.message}


LINK_DOWN = "link_down"
NEEDS_RESET = "needs_reset"
ESTOP_LATCHED = "estop_latched"
NOT_RUN = "not_run"

WHEELS_DO_NOT_FOLLOW = ("the wheels do not follow the command: the board's motors switch is "
                        "off, or they are blocked")
POWER_UP_GAINS = (
    "power-up gains: the robot will barely move (the board was reset, and the PID gains in "
    "force are the firmware's power-up defaults, 0.1); set gains (PUT /api/config/pid or "
    "--profile) in Config, before Run.")
UNKNOWN_GAINS = (
    "the PID gains in force are not known (the server has not configured this board since "
    "it started); set them (PUT /api/config/pid or --profile) in Config to be sure.")


def setpoint_held(linear: float, angular: float) -> str:
    """The warning for a non-zero setpoint left on a board outside Run."""
    turning = f", {angular:.2f} rad/s" if angular else ""
    return (f"the board still holds {linear:.2f} m/s{turning}; its motors button would drive "
            "the wheels; reset the board")
