"""What the stock firmware cannot survive, and the server's guard (firmware.md, "What the
code really does"): no Run → Config. What the board needs (a reset, gains) is the safety
model's (`model.py`, `hazards.py`).

`Settings.firmware` says which board is on the line: "stock" (upstream 1d7d1ae, the default)
or "fixed" (a board whose Run → Config works). Bad LED voltages and ticks ≥ 2^31 are refused
by the schemas; this module covers what depends on the board's state.
"""

from __future__ import annotations

from p3dx_web.safety.mode import RobotMode

RUN_TO_CONFIG_REFUSED = (
    "not sent: this firmware cannot leave Run without a reset (its ModeChange_Config fails "
    "with Error_Hal and leaves the motors off until the board is reset). Configure before "
    "Run, or power-cycle the board (its reset button; in the demo, POST /api/demo/power-cycle)"
    "; for a firmware with this fixed, start the server with --firmware fixed.")
UNKNOWN_TO_CONFIG_REFUSED = (
    "not sent: the board's mode is not known yet, and on this firmware ModeChange_Config in "
    "Run leaves the motors off until a reset; try again once the mode is known.")
def mode_change_refusal(firmware: str, target: str, mode: RobotMode) -> str | None:
    """Why the server will not send a mode change to target now (None: send it)."""
    if firmware == "fixed" or target != "config":
        return None
    if mode is RobotMode.RUN:
        return RUN_TO_CONFIG_REFUSED
    if mode is RobotMode.UNKNOWN:
        return UNKNOWN_TO_CONFIG_REFUSED
    return None
