"""ModeTracker: the mode inference table, one case per row of firmware.md that matters."""

from __future__ import annotations

import pytest

from p3dx_web.safety.mode import Followup, ModeTracker, RobotMode
from protocol import MessageType, Response, Result

T = MessageType
OK = Response(result=Result.Ok)
NA = Response(result=Result.Error_Command_NotAvailable)
CRC = Response(result=Result.Error_UART_Crc)
BASELINE_REJECTED = Response(result=Result.Error_MessageHandler_Config_NonPositiveBaseline)


def tracker_in(mode: RobotMode) -> ModeTracker:
    tracker = ModeTracker()
    tracker.mode = mode
    return tracker


CASES = [
    # (believed, request, answer, mode after, follow-up)
    ("config", T.ModeChange_Run, OK, "run", Followup.ZERO_VELOCITY),
    ("run", T.ModeChange_Config, OK, "config", Followup.NONE),
    ("run", T.Run_GetStatus, OK, "run", Followup.NONE),
    # Left Run by itself (watchdog, reset, or the button's long press: driving, no watchdog)
    ("run", T.Run_GetStatus, NA, "unknown", Followup.EMERGENCY_STOP),
    ("run", T.Run_SetVelocity, NA, "unknown", Followup.EMERGENCY_STOP),
    ("config", T.Run_GetStatus, NA, "config", Followup.NONE),
    ("emergency", T.Run_SetVelocity, NA, "emergency", Followup.NONE),
    ("unknown", T.Run_SetVelocity, OK, "run", Followup.NONE),
    ("unknown", T.Run_SetVelocity, NA, "unknown", Followup.PROBE_CONFIG),
    ("config", T.Config_PID, OK, "config", Followup.NONE),
    ("config", T.Config_Robot, BASELINE_REJECTED, "config", Followup.NONE),
    ("config", T.Config_LED, NA, "unknown", Followup.ZERO_VELOCITY),
    ("run", T.Config_LED, NA, "run", Followup.NONE),
    ("run", T.Emergency_Begin, OK, "emergency", Followup.NONE),
    ("emergency", T.Emergency_Begin, NA, "emergency", Followup.NONE),
    ("emergency", T.Emergency_End, OK, "unknown", Followup.ZERO_VELOCITY),
    ("run", T.ModeChange_Run, NA, "run", Followup.NONE),
    ("config", T.ModeChange_Run, NA, "unknown", Followup.ZERO_VELOCITY),
    ("run", T.Run_GetStatus, CRC, "run", Followup.NONE),
    ("config", T.ModeChange_Run, None, "unknown", Followup.ZERO_VELOCITY),
    ("run", T.Run_GetStatus, None, "run", Followup.NONE),
]


@pytest.mark.parametrize(("believed", "kind", "answer", "after", "followup"), CASES)
def test_transition(
    believed: str, kind: MessageType, answer: Response | None, after: str, followup: Followup
) -> None:
    tracker = tracker_in(RobotMode(believed))
    assert tracker.observe(kind, answer) is followup
    assert tracker.mode is RobotMode(after)


def test_probe_led_ok_means_config_and_asks_for_the_profile() -> None:
    tracker = tracker_in(RobotMode.UNKNOWN)
    assert tracker.observe(T.Run_SetVelocity, NA) is Followup.PROBE_CONFIG
    assert tracker.observe(T.Config_LED, OK) is Followup.APPLY_PROFILE
    assert tracker.mode is RobotMode.CONFIG


def test_probe_led_refused_means_emergency() -> None:
    tracker = tracker_in(RobotMode.UNKNOWN)
    tracker.observe(T.Run_SetVelocity, NA)
    assert tracker.observe(T.Config_LED, NA) is Followup.NONE
    assert tracker.mode is RobotMode.EMERGENCY


def test_emergency_end_then_zero_probe_learns_the_remembered_mode() -> None:
    tracker = tracker_in(RobotMode.EMERGENCY)
    assert tracker.observe(T.Emergency_End, OK) is Followup.ZERO_VELOCITY
    assert tracker.observe(T.Run_SetVelocity, NA) is Followup.PROBE_CONFIG
    assert tracker.observe(T.Config_LED, OK) is Followup.APPLY_PROFILE
    assert tracker.mode is RobotMode.CONFIG


def test_leaving_run_by_itself_is_stopped_then_learned_as_emergency() -> None:
    tracker = tracker_in(RobotMode.RUN)
    assert tracker.observe(T.Run_GetStatus, NA) is Followup.EMERGENCY_STOP
    assert tracker.observe(T.Emergency_Begin, OK) is Followup.NONE
    assert tracker.mode is RobotMode.EMERGENCY
