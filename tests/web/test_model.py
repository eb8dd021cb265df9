"""BoardModel by sequence tables: rows of (what went out, what came back, the follow-ups the
model sent with the board's answers to them) each followed by the state expected.

Pure and in virtual time: no port, no thread. The end-to-end tests against the emulator
(test_safety*.py, test_firmware_board.py, test_model_board.py) check the wiring.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import pytest

from p3dx_web.safety.hazards import POWER_UP_GAINS, UNKNOWN_GAINS, WHEELS_DO_NOT_FOLLOW, Hazard
from p3dx_web.safety.model import BoardModel
from protocol import (
    DEFAULT_PID,
    ConfigPid,
    EmergencyBegin,
    EmergencyEnd,
    MessageType,
    ModeChangeConfig,
    ModeChangeRun,
    PidConstants,
    Request,
    Response,
    Result,
    RunGetStatus,
    RunSetVelocity,
)

T = MessageType
OK = Response(result=Result.Ok)
NA = Response(result=Result.Error_Command_NotAvailable)
HAL = Response(result=Result.Error_Hal)
GAINS = ConfigPid(*(PidConstants(2.0, 0.5, 0.0) for _ in range(3)))


def moving(linear: float) -> Response:
    """A status answer whose wheels turn at linear m/s."""
    return Response(result=Result.Ok, velocity_linear=linear)


@dataclass
class Row:
    """One exchange: sent → answered; then the follow-ups expected, with the board's answers;
    then what the model must say (keys of `BoardState.as_dict`, plus `hazard`, `warning`)."""

    sent: Request | str
    answered: Response | None = None
    then: list[tuple[MessageType, Response | None]] = field(default_factory=list)
    expect: dict[str, Any] = field(default_factory=dict)
    at: float | None = None
    """The virtual time of the exchange (s)."""


class Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


class Listener:
    def __init__(self) -> None:
        self.latches: list[tuple[bool, str]] = []
        self.notices: list[str] = []

    def on_latch(self, latched: bool, by: str, hazard: Hazard | None) -> None:
        self.latches.append((latched, by))

    def on_notice(self, kind: str, message: str) -> None:
        self.notices.append(kind)

    def on_changed(self) -> None:
        pass


def play(rows: list[Row], profile: list[Request] | None = None) -> tuple[BoardModel, Listener]:
    """Feed rows to a fresh model; check each row's follow-ups and state."""
    clock, listener = Clock(), Listener()
    model = BoardModel(profile or [], clock=clock, listener=listener)
    for number, row in enumerate(rows):
        if row.at is not None:
            clock.now = row.at
        script = list(row.then)

        def transact(request: Request, script: list[Any] = script, n: int = number) -> Any:
            assert script, f"row {n}: unexpected follow-up {request.type.name}"
            kind, answer = script.pop(0)
            assert request.type is kind, f"row {n}: sent {request.type.name}, not {kind.name}"
            return answer

        if isinstance(row.sent, str):
            first = _action(model, row.sent)
            for request in first:  # a re-learning: what the model asks for goes out
                model.after(request, transact(request), transact)
            if row.sent.startswith("link_up"):
                model.learned()
        else:
            model.after(row.sent, row.answered, transact)
        assert not script, f"row {number}: follow-ups not sent: {[k.name for k, _ in script]}"
        check(model, row.expect, number)
    return model, listener


def _action(model: BoardModel, action: str) -> list[Request]:
    if action == "link_up":
        return model.relearn(after_action=False)
    if action == "link_down":
        model.link_lost()
        return []
    if action.startswith("latch:"):
        model.latch_by(action.split(":", 1)[1])
        return []
    if action == "arm_release":
        model.arm_release()
        return []
    if action == "board_was_reset":
        model.board_was_reset()
        return []
    if action == "powered_up":
        model.powered_up()
        return []
    raise AssertionError(action)


def check(model: BoardModel, expect: dict[str, Any], number: int) -> None:
    state = model.snapshot()
    shown = state.as_dict()
    for key, value in expect.items():
        if key == "hazard":
            got: Any = state.hazard
        elif key == "blocker":
            got = None if state.blocker is None else state.blocker.code
        elif key == "warning":
            assert any(value in w for w in state.warnings), f"row {number}: {state.warnings}"
            continue
        elif key == "no_warning":
            assert not any(value in w for w in state.warnings), f"row {number}: {state.warnings}"
            continue
        elif key == "held":
            got = (state.setpoint.held.value, state.setpoint.linear)
        else:
            got = shown[key]
        assert got == value, f"row {number}: {key} is {got!r}, expected {value!r}"


START_IN_CONFIG = [
    Row("link_up", then=[(T.Run_SetVelocity, NA), (T.Config_LED, OK)],
        expect={"mode": "config", "latched": False, "blocker": "not_run", "configured": None,
                "warning": UNKNOWN_GAINS}),
]
IN_RUN = [
    *START_IN_CONFIG,
    Row(ModeChangeRun(), OK, then=[(T.Run_SetVelocity, OK)],
        expect={"mode": "run", "blocker": None, "held": ("zero", 0.0)}),
]
DRIVING = [
    *IN_RUN,
    Row(RunSetVelocity(0.3, 0.0), moving(0.3), at=1.0,
        expect={"held": ("value", 0.3), "wheels_follow": True}),
]


def test_start_up_found_in_config_gets_the_profile_and_nothing_may_drive() -> None:
    model, _ = play([
        Row("link_up", then=[(T.Run_SetVelocity, NA), (T.Config_LED, OK), (T.Config_PID, OK)],
            expect={"mode": "config", "configured": True, "blocker": "not_run",
                    "config_origin": {"robot": "unknown", "pid": "accepted", "led": "accepted"}}),
    ], profile=[GAINS])
    assert model.profile_pending is False


def test_link_drop_while_driving_the_watchdog_emergency_is_latched_by_the_server() -> None:
    """Seen 3: the watchdog's Emergency after a 4 s cut was shown unlatched, no event."""
    _, listener = play([
        *DRIVING,
        Row("link_down", expect={"connected": False, "blocker": "link_down", "mode": "unknown"}),
        Row("link_up", then=[(T.Run_SetVelocity, NA), (T.Config_LED, NA)],
            expect={"mode": "emergency", "latched": True, "latch_source": "firmware",
                    "hazard": Hazard.UNREQUESTED_EMERGENCY, "blocker": "estop_latched",
                    "held": ("value", 0.3),
                    "warning": "the board still holds 0.30 m/s; its motors button would drive"}),
    ])
    assert listener.latches[-1] == (True, "firmware")


def test_a_board_leaving_emergency_by_itself_while_latched_is_stopped_again() -> None:
    """Seen 3: the user button put it back in Run at the old setpoint; teleop could drive."""
    play([
        *DRIVING,
        Row("latch:api", expect={"latched": True, "blocker": "estop_latched"}),
        Row(RunSetVelocity(0.0, 0.0), OK, expect={"held": ("zero", 0.0)}),
        Row(EmergencyBegin(), OK, expect={"mode": "emergency", "latch_source": "api",
                                          "generation": 1}),
        Row(RunGetStatus(), OK, then=[(T.Run_SetVelocity, OK), (T.Emergency_Begin, OK)],
            expect={"mode": "emergency", "latched": True, "latch_source": "firmware",
                    "generation": 2, "hazard": Hazard.LEFT_EMERGENCY_WHILE_LATCHED}),
    ])


def test_a_board_leaving_emergency_into_config_while_latched_is_stopped_again() -> None:
    model, _ = play([*IN_RUN, Row("latch:api"), Row(EmergencyBegin(), OK)])
    model.after(model.probe_led, OK, lambda request: OK)  # the Config probe: Ok → Config
    assert model.latch.latched and model.tracker.mode.value == "emergency"
    assert model.hazard is Hazard.LEFT_EMERGENCY_WHILE_LATCHED


def test_a_release_unlatches_on_the_answer_and_zeroes_in_run() -> None:
    _, listener = play([
        *DRIVING,
        Row("latch:api"),
        Row(RunSetVelocity(0.0, 0.0), OK),
        Row(EmergencyBegin(), OK),
        Row("arm_release"),
        Row(EmergencyEnd(), OK, then=[(T.Run_SetVelocity, OK)],
            expect={"mode": "run", "latched": False, "hazard": None, "blocker": None,
                    "held": ("zero", 0.0)}),
    ])
    assert listener.latches[-1] == (False, "release")


def test_a_latch_newer_than_the_release_stands() -> None:
    play([
        *IN_RUN,
        Row("latch:api"),
        Row(EmergencyBegin(), OK),
        Row("arm_release"),
        Row("latch:ros2"),
        Row(EmergencyEnd(), OK, then=[(T.Run_SetVelocity, OK), (T.Emergency_Begin, OK)],
            expect={"mode": "emergency", "latched": True, "latch_source": "ros2",
                    "hazard": None}),
    ])


def test_left_run_by_itself_into_config_needs_a_said_reset_then_power_up_gains() -> None:
    """Seen 1 and 4: after the long press, the setpoint is said; after the reset the
    configuration in force is the power-up one."""
    play([
        *DRIVING,
        Row(RunGetStatus(), NA, then=[(T.Emergency_Begin, OK)],
            expect={"mode": "emergency", "latched": True, "latch_source": "firmware",
                    "hazard": Hazard.LONG_PRESS_IN_CONFIG, "blocker": "needs_reset",
                    "warning": "the board still holds 0.30 m/s"}),
        Row("board_was_reset",
            expect={"hazard": None, "held": ("zero", 0.0), "configured": False,
                    "warning": POWER_UP_GAINS, "blocker": "estop_latched",
                    "config_origin": {"robot": "defaults", "pid": "defaults", "led": "defaults"}}),
        Row("arm_release"),
        Row(EmergencyEnd(), NA, then=[(T.Run_SetVelocity, NA), (T.Config_LED, OK)],
            expect={"mode": "config", "latched": False, "blocker": "not_run"}),
    ])


def test_left_run_by_watchdog_is_latched_and_a_release_back_to_run_is_enough() -> None:
    play([
        *DRIVING,
        Row(RunGetStatus(), NA, then=[(T.Emergency_Begin, NA)],
            expect={"mode": "emergency", "hazard": Hazard.LEFT_RUN, "blocker": "estop_latched",
                    "latch_source": "firmware"}),
        Row("arm_release"),
        Row(EmergencyEnd(), OK, then=[(T.Run_SetVelocity, OK)],
            expect={"mode": "run", "hazard": None, "latched": False, "blocker": None}),
    ])


def test_found_in_config_after_a_loss_is_stopped_and_its_configuration_is_power_up() -> None:
    play([
        *DRIVING,
        Row("link_down"),
        Row("link_up", then=[(T.Run_SetVelocity, NA), (T.Config_LED, OK),
                             (T.Emergency_Begin, OK)],
            expect={"mode": "emergency", "hazard": Hazard.FOUND_IN_CONFIG, "latched": True,
                    "configured": False, "blocker": "needs_reset"}),
    ])


def test_a_reconnect_that_was_no_reset_keeps_the_configuration() -> None:
    """Seen 5: "gains unknown… will not move" after a mere reconnect."""
    play([
        *START_IN_CONFIG,
        Row(GAINS, OK, expect={"configured": True}),
        Row(ModeChangeRun(), OK, then=[(T.Run_SetVelocity, OK)]),
        Row("link_down"),
        Row("link_up", then=[(T.Run_SetVelocity, OK)],
            expect={"mode": "run", "configured": True, "no_warning": "gains",
                    "blocker": None}),
    ])


def test_power_up_gains_are_said_only_when_in_force() -> None:
    play([
        *START_IN_CONFIG,
        Row(ConfigPid(DEFAULT_PID.left, DEFAULT_PID.right, DEFAULT_PID.cross), OK,
            expect={"configured": False, "warning": POWER_UP_GAINS}),
        Row(GAINS, OK, expect={"configured": True, "no_warning": "power-up gains"}),
        Row("powered_up", expect={"configured": False, "warning": POWER_UP_GAINS}),
    ])


def test_a_zero_answered_not_available_is_not_obeyed() -> None:
    """Seen 7: `command` showed a refused zero as if obeyed."""
    play([
        *DRIVING,
        Row(RunSetVelocity(0.0, 0.0), NA, then=[(T.Emergency_Begin, NA)],
            expect={"held": ("value", 0.3), "latched": True}),
    ])


def test_the_wheels_that_do_not_follow_are_said_after_a_third_of_a_second() -> None:
    """Seen 2: the motors button off in Run; Run, command 0.3, no warning."""
    _, listener = play([
        *DRIVING,
        Row(RunSetVelocity(0.3, 0.0), moving(0.0), at=2.0, expect={"wheels_follow": True}),
        Row(RunGetStatus(), moving(0.0), at=2.2, expect={"wheels_follow": True}),
        Row(RunGetStatus(), moving(0.0), at=2.35,
            expect={"wheels_follow": False, "warning": WHEELS_DO_NOT_FOLLOW, "blocker": None}),
        Row(RunGetStatus(), moving(0.29), at=2.4,
            expect={"wheels_follow": True, "no_warning": WHEELS_DO_NOT_FOLLOW}),
        Row(RunSetVelocity(0.0, 0.0), moving(0.0), at=2.5, expect={"wheels_follow": None}),
    ])
    assert listener.notices.count("wheels_do_not_follow") == 1


@pytest.mark.parametrize(("failure", "answer", "hazard"), [
    (ModeChangeConfig(), HAL, Hazard.MOTORS_OFF_AFTER_CONFIG),
    (ModeChangeRun(), HAL, Hazard.RUN_UNREACHABLE_HAL),
    (ModeChangeRun(), Response(result=Result.Error_InvalidArguments),
     Hazard.RUN_UNREACHABLE_ARGS),
])
def test_a_board_needing_a_reset_blocks_until_seen_in_config(
        failure: Request, answer: Response, hazard: Hazard) -> None:
    rows = IN_RUN if isinstance(failure, ModeChangeConfig) else START_IN_CONFIG
    model, listener = play([*rows, Row(failure, answer,
                                       expect={"hazard": hazard, "blocker": "needs_reset"})])
    assert listener.notices == ["board_needs_reset"]
    assert model.velocity_allowed() is False


def test_the_velocity_slot_follows_the_one_rule() -> None:
    model, _ = play(IN_RUN)
    assert model.velocity_allowed()
    model.latch_by("api")
    assert not model.velocity_allowed() and model.blocker().code == "estop_latched"
    model.link_lost()
    assert model.blocker().code == "link_down"


def test_found_in_emergency_at_start_is_latched_and_a_release_into_config_waits() -> None:
    play([
        Row("link_up", then=[(T.Run_SetVelocity, NA), (T.Config_LED, NA)],
            expect={"mode": "emergency", "latched": True, "latch_source": "firmware",
                    "hazard": Hazard.UNREQUESTED_EMERGENCY}),
        Row("arm_release"),
        Row(EmergencyEnd(), OK, then=[(T.Run_SetVelocity, NA), (T.Config_LED, OK),
                                      (T.Emergency_Begin, OK)],
            expect={"mode": "emergency", "latched": True,
                    "hazard": Hazard.MAY_DRIVE_IN_CONFIG, "blocker": "needs_reset"}),
    ])


# ---- found by the third independent review (each failed before its fix) ----

CRC = Response(result=Result.Error_UART_Crc)


def test_found_in_config_an_emergency_begin_lost_three_times_goes_again_at_the_next_poll() -> None:
    play([
        *DRIVING,
        Row("link_down"),
        Row("link_up", then=[(T.Run_SetVelocity, NA), (T.Config_LED, OK),
                             (T.Emergency_Begin, None), (T.Emergency_Begin, None),
                             (T.Emergency_Begin, None), (T.Run_SetVelocity, NA),
                             (T.Config_LED, OK)],
            expect={"mode": "config", "hazard": Hazard.FOUND_IN_CONFIG, "latched": True}),
        Row(RunGetStatus(), NA, then=[(T.Emergency_Begin, OK)], expect={"mode": "emergency"}),
    ])


def test_a_long_press_whose_emergency_begins_are_all_lost_is_stopped_at_the_next_poll() -> None:
    play([
        *DRIVING,
        Row(RunGetStatus(), NA, then=[
            (T.Emergency_Begin, None), (T.Emergency_Begin, None), (T.Emergency_Begin, None),
            (T.Run_SetVelocity, NA), (T.Config_LED, OK), (T.Emergency_Begin, None),
            (T.Emergency_Begin, None), (T.Emergency_Begin, None), (T.Run_SetVelocity, NA),
            (T.Config_LED, OK)],
            expect={"mode": "config", "latched": True}),
        Row(RunGetStatus(), NA, then=[(T.Emergency_Begin, OK)], expect={"mode": "emergency"}),
    ])


def test_found_in_config_an_emergency_begin_that_drew_a_uart_error_goes_again() -> None:
    play([
        *DRIVING,
        Row("link_down"),
        Row("link_up", then=[(T.Run_SetVelocity, NA), (T.Config_LED, OK),
                             (T.Emergency_Begin, CRC)],
            expect={"mode": "config", "hazard": Hazard.FOUND_IN_CONFIG, "latched": True}),
        Row(RunGetStatus(), NA, then=[(T.Emergency_Begin, OK)], expect={"mode": "emergency"}),
    ])


def test_an_estop_in_config_whose_emergency_begin_drew_a_uart_error_is_sent_again() -> None:
    play([
        *START_IN_CONFIG,
        Row("latch:api"),
        Row(EmergencyBegin(), CRC, then=[(T.Emergency_Begin, OK)],
            expect={"mode": "emergency", "latched": True}),
    ])


def test_a_release_overtaken_by_a_new_latch_into_config_still_counts_as_may_drive() -> None:
    model, _ = play([
        *DRIVING,
        Row(RunGetStatus(), NA, then=[(T.Emergency_Begin, NA)],
            expect={"mode": "emergency", "hazard": Hazard.LEFT_RUN}),
        Row("arm_release"),
        Row("latch:api"),
        Row(EmergencyEnd(), OK, then=[(T.Run_SetVelocity, NA), (T.Config_LED, OK),
                                      (T.Emergency_Begin, OK)],
            expect={"mode": "emergency", "latched": True}),
    ])
    assert model.hazard is not None and model.hazard.may_drive
    assert model.vetoes(EmergencyEnd()) is not None  # the next release needs board_reset


def test_an_emergency_end_queued_before_the_board_was_found_in_config_is_vetoed() -> None:
    """The release was checked on the loop; a Config probe answered while it waited."""
    model, _ = play([
        *DRIVING,
        Row(RunGetStatus(), NA, then=[(T.Emergency_Begin, NA)],
            expect={"mode": "emergency", "hazard": Hazard.LEFT_RUN}),
    ])
    assert model.vetoes(EmergencyEnd()) is None  # checked on the loop: may go
    model.arm_release()
    play_more = Row(model.probe_led, OK, then=[(T.Emergency_Begin, OK)],
                    expect={"mode": "emergency", "latched": True})
    model.after(play_more.sent, play_more.answered,  # type: ignore[arg-type]
                lambda request: OK if request.type is T.Emergency_Begin else None)
    assert model.hazard is not None and model.hazard.may_drive
    assert model.vetoes(EmergencyEnd()) is not None  # judged again when it would go out
