"""The board's inputs from outside (`emulator.controls`): parsing, the firmware's button rules
in virtual time, UART errors through the wire, and the dump."""

from __future__ import annotations

import json

import pytest

from emulator import Emulator, EmulatorConfig, Mode
from emulator.controls import HELP, UART_ERRORS, BoardAction, apply, parse
from protocol import (
    EmergencyBegin,
    MessageType,
    ModeChangeRun,
    Result,
    RunGetStatus,
    RunSetVelocity,
    encode,
)

from .conftest import answer, drive_config, send


def do(emulator: Emulator, line: str) -> dict[str, object] | None:
    """Parse a command line and apply it."""
    return apply(parse(line), emulator)


@pytest.mark.parametrize(("line", "action"), [
    ("user-press", BoardAction("user-press")),
    ("  USER-release \n", BoardAction("user-release")),
    ("motors-click", BoardAction("motors-click")),
    ("uart-error FE", BoardAction("uart-error", uart_error="fe")),
    ("battery 11.8", BoardAction("battery", volts=11.8)),
    ("dump", BoardAction("dump")),
])
def test_commands_parse(line: str, action: BoardAction) -> None:
    assert parse(line) == action


@pytest.mark.parametrize(("line", "message"), [
    ("", "empty"),
    ("fault-pin", "unknown command 'fault-pin'"),
    ("user-press now", "takes no argument"),
    ("uart-error", "one of pe|ne|fe|ore|rto"),
    ("uart-error xyz", "one of pe|ne|fe|ore|rto"),
    ("battery", "one voltage"),
    ("battery twelve", "a voltage in volts"),
    ("battery nan", "a voltage in volts"),
    ("battery inf", "a voltage in volts"),
])
def test_bad_commands_are_refused_with_a_reason(line: str, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        parse(line)


def test_actions_refuse_arguments_they_do_not_take() -> None:
    with pytest.raises(ValueError, match="takes no voltage"):
        BoardAction("user-press", volts=1.0)
    with pytest.raises(ValueError, match="takes no UART error"):
        BoardAction("battery", uart_error="fe", volts=12.0)


def test_help_lists_every_command_and_says_there_is_no_fault_pin() -> None:
    for word in ("user-press", "user-release", "motors-press", "motors-release", "uart-error",
                 "battery VOLTS", "dump", "200 ms", "2 s", "no interrupt", "fault pins"):
        assert word in HELP


def test_short_press_by_edges_enters_emergency_in_any_mode() -> None:
    for setup in ([], [ModeChangeRun()]):
        emulator = Emulator()
        for message in setup:
            send(emulator, message)
        emulator.advance(0.5)
        before = emulator.mode
        do(emulator, "user-press")
        emulator.advance(0.5)
        do(emulator, "user-release")
        assert emulator.mode is Mode.EMERGENCY
        assert emulator.firmware.state.previous_mode is before


def test_press_released_within_200_ms_does_nothing_and_a_press_right_after_reset_neither() -> None:
    emulator = drive_config()
    emulator.advance(0.5)
    do(emulator, "user-press")
    emulator.advance(0.15)
    do(emulator, "user-release")  # ignored: within 200 ms of the press
    emulator.advance(1.0)
    assert emulator.mode is Mode.RUN
    assert emulator.user_pressed is False  # the pin is up; the firmware still thinks it down
    fresh = Emulator()
    do(fresh, "user-press")  # within 200 ms of reset: the debounce counts from 0
    fresh.advance(0.5)
    do(fresh, "user-release")  # taken: a release 500 ms after the press time's reset value
    assert fresh.mode is Mode.EMERGENCY


def test_two_second_press_is_emergency_end_in_any_mode_even_run() -> None:
    """In Run the stock firmware goes to the remembered mode: Config, driving on (13)."""
    emulator = drive_config(Emulator(EmulatorConfig(watchdog_ms=600_000)))
    send(emulator, RunSetVelocity(0.3, 0.0))
    emulator.advance(0.5)
    do(emulator, "user-press")
    emulator.advance(2.0)
    do(emulator, "user-release")
    assert emulator.mode is Mode.CONFIG
    emulator.advance(0.5)
    assert emulator.wheel_speeds[0] > 0.2
    emulator = drive_config()
    send(emulator, EmergencyBegin())
    emulator.advance(0.5)
    do(emulator, "user-long")
    emulator.advance(1.9)
    assert emulator.mode is Mode.EMERGENCY
    emulator.advance(0.2)
    assert emulator.mode is Mode.RUN


def test_button_edges_must_alternate() -> None:
    emulator = Emulator()
    emulator.advance(0.5)
    with pytest.raises(ValueError, match="already up"):
        do(emulator, "user-release")
    do(emulator, "user-press")
    with pytest.raises(ValueError, match="already down"):
        do(emulator, "user-press")
    with pytest.raises(ValueError, match="still held"):
        do(emulator, "user-short")
    do(emulator, "motors-press")
    with pytest.raises(ValueError, match="already down"):
        do(emulator, "motors-click")


def test_motors_button_toggles_on_its_press_only_in_any_mode_with_a_debounce() -> None:
    emulator = drive_config(Emulator(EmulatorConfig(watchdog_ms=600_000)))
    send(emulator, RunSetVelocity(0.3, 0.0))
    emulator.advance(0.5)
    do(emulator, "motors-press")
    assert not any(m.enabled for m in emulator.hardware.motors)
    emulator.advance(0.05)
    do(emulator, "motors-release")  # no interrupt on the rising edge
    assert not any(m.enabled for m in emulator.hardware.motors)
    emulator.advance(0.1)
    do(emulator, "motors-click")  # 150 ms after the last press taken: ignored
    assert not any(m.enabled for m in emulator.hardware.motors)
    emulator.advance(0.1)
    do(emulator, "motors-click")
    assert all(m.enabled for m in emulator.hardware.motors)
    emulator.advance(0.3)
    assert emulator.duty[0] > 0  # Run: the loop drives them at once
    send(emulator, EmergencyBegin())
    emulator.advance(0.3)
    do(emulator, "motors-click")  # Emergency: the button still starts the drivers
    assert all(m.enabled for m in emulator.hardware.motors)
    assert emulator.mode is Mode.EMERGENCY


@pytest.mark.parametrize("code", sorted(UART_ERRORS))
def test_uart_error_sends_a_type_0_frame_with_its_code(code: str) -> None:
    emulator = drive_config()
    emulator.feed(b"\x00" * 7)
    do(emulator, f"uart-error {code}")
    frame = answer(emulator.advance(0.0))
    assert (frame.type, frame.result) == (MessageType.None_, UART_ERRORS[code])
    assert emulator.pending_bytes == 0
    emulator.settle()
    assert send(emulator, RunGetStatus()).result == Result.Ok


def test_uart_error_while_the_board_answers_comes_after_the_answer() -> None:
    emulator = drive_config()
    out = emulator.feed(encode(RunGetStatus()))
    do(emulator, "uart-error ne")
    assert emulator.advance(0.0) == b""
    out += emulator.settle()
    first, second = answer(out[:41]), answer(out[41:])
    assert first.type is MessageType.Response and first.result == Result.Ok
    assert (second.type, second.result) == (MessageType.None_, Result.Error_UART_Noise)


def test_battery_sets_the_voltage_within_the_batterys_range_only() -> None:
    emulator = Emulator(EmulatorConfig())
    do(emulator, "battery 11.6")
    assert emulator.battery_voltage == pytest.approx(11.6)
    for bad in ("battery 10.5", "battery 13.5"):
        with pytest.raises(ValueError, match=r"within 11\.0 and 12\.9 V"):
            do(emulator, bad)
    assert emulator.battery_voltage == pytest.approx(11.6)


def test_dump_is_the_firmwares_state_as_json() -> None:
    emulator = drive_config()
    send(emulator, RunSetVelocity(0.2, 0.0))
    emulator.advance(0.5)
    state = do(emulator, "dump")
    assert state is not None
    decoded = json.loads(json.dumps(state))
    assert decoded["mode"] == "run" and decoded["previous_mode"] == "config"
    assert decoded["setpoints"] == pytest.approx([0.2, 0.2])
    assert decoded["motors_enabled"] == [True, True] and decoded["control_running"] is True
    assert decoded["hal_ms"] <= decoded["uptime"] * 1000
    assert decoded["user_button"] == "up" and decoded["odometry"]["x"] > 0


def test_the_motors_button_in_config_leaves_run_unreachable_until_a_reset() -> None:
    """It starts the PWM channels; ModeChange_Run's motor init then finds them running
    (Error_Hal), after starting the encoders, which every later ModeChange_Run finds running
    too, as after a bad LED config (7). A reset clears it."""
    emulator = Emulator()
    emulator.advance(0.5)
    do(emulator, "motors-click")
    assert send(emulator, ModeChangeRun()).result == Result.Error_Hal
    emulator.advance(0.5)
    do(emulator, "motors-click")  # the drivers off again: the encoders still run
    assert send(emulator, ModeChangeRun()).result == Result.Error_Hal
    assert emulator.mode is Mode.CONFIG
    emulator.power_cycle()
    assert send(emulator, ModeChangeRun()).result == Result.Ok
