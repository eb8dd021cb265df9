"""The server against the faithful emulator's bugs through the wire: Run → Config breaking
the motors, the button's long press, a UART error that stops nothing, the demo's power cycle."""

from __future__ import annotations

import time
from collections.abc import Iterator

import pytest
from fastapi.testclient import TestClient

from emulator import Emulator, EmulatorConfig, Mode
from emulator.transport import EmulatorHandle, serve_pty
from p3dx_web.app import create_app
from p3dx_web.core.settings import Settings
from p3dx_web.safety.hazards import Hazard
from protocol import ConfigLed, MessageType, ModeChangeRun, Result, encode

from .conftest import (
    BASE_URL,
    controller_of,
    received_types,
    running_client,
    sent,
    server_settings,
    wait_for,
)


def to_run(client: TestClient) -> None:
    response = client.post("/api/mode", json={"mode": "run"})
    assert response.status_code == 200, response.text


def drive(client: TestClient, linear: float = 0.2) -> None:
    response = client.post("/api/velocity", json={"linear": linear, "angular": 0.0})
    assert response.status_code == 200, response.text


def next_event(socket: object, kind: str) -> dict[str, object]:
    while True:
        message = socket.receive_json()  # type: ignore[attr-defined]
        if message.get("type") == "event" and message.get("kind") == kind:
            return dict(message)


@pytest.fixture
def fixed_board() -> Iterator[EmulatorHandle]:
    handle = serve_pty(Emulator(EmulatorConfig(watchdog_ms=500, firmware="fixed")))
    yield handle
    handle.close()


def test_fixed_firmware_lets_run_to_config_through(fixed_board: EmulatorHandle) -> None:
    with running_client(server_settings(fixed_board, firmware="fixed")) as client:
        to_run(client)
        response = client.post("/api/mode", json={"mode": "config"})
        state = client.get("/api/state").json()
    assert response.status_code == 200 and response.json()["result"] == "Ok"
    assert state["mode"] == "config" and state["needs_reset"] is None
    assert fixed_board.emulator.mode is Mode.CONFIG


def test_error_hal_after_run_to_config_says_motors_off_and_refuses_velocity(
    board: EmulatorHandle
) -> None:
    # A server told the firmware is fixed, on a stock board: the Error_Hal comes back.
    with running_client(server_settings(board, firmware="fixed")) as client, \
            client.websocket_connect("ws://127.0.0.1:8000/ws/teleop") as teleop:
        to_run(client)
        drive(client)
        response = client.post("/api/mode", json={"mode": "config"})
        notice = next_event(teleop, "board_needs_reset")
        state = client.get("/api/state").json()
        velocity = client.post("/api/velocity", json={"linear": 0.2, "angular": 0.0})
    assert response.status_code == 409
    assert response.json()["result"] == "Error_Hal"
    assert "until the board is reset" in response.json()["detail"]
    assert state["mode"] == "run" and "until the board is reset" in state["needs_reset"]
    assert state["needs_reset"] in state["warnings"]
    assert "until the board is reset" in str(notice["message"])
    assert velocity.status_code == 409 and velocity.json()["sent"] is False
    assert "reset" in velocity.json()["detail"]


def test_long_press_in_run_is_stopped_with_emergency_begin_and_latched(
    board: EmulatorHandle
) -> None:
    with running_client(server_settings(board)) as client, \
            client.websocket_connect("ws://127.0.0.1:8000/ws/teleop") as teleop:
        to_run(client)
        drive(client)
        wait_for(lambda: board.emulator.setpoints[0] > 0.0, what="motion")
        with board.lock:  # released 2.05 s later: into Config, still driving, no watchdog
            board.emulator.press_user_button(long=True)
        wait_for(lambda: board.emulator.mode is Mode.EMERGENCY, timeout=10.0,
                 what="Emergency_Begin")
        notice = next_event(teleop, "estop_latched")
        state = client.get("/api/state").json()
        refused = client.post("/api/velocity", json={"linear": 0.1, "angular": 0.0})
        # Emergency_Begin answered Ok: it was in Config, not in Emergency (the watchdog), so
        # releasing would restart its motors there: refused before the wire.
        release = client.post("/api/emergency", json={"active": False})
        after = client.get("/api/state").json()
    assert state["emergency"] == {"active": True, "latched": True, "source": "firmware"}
    assert "long press" in str(notice["message"])
    assert refused.status_code == 409
    assert release.status_code == 409 and release.json()["sent"] is False
    assert Hazard.LONG_PRESS_IN_CONFIG.message in release.json()["detail"]
    assert after["emergency"]["latched"] is True
    assert after["needs_reset"] == Hazard.LONG_PRESS_IN_CONFIG.message
    assert board.emulator.mode is Mode.EMERGENCY
    types = received_types(board)
    assert types.count(MessageType.Emergency_Begin) == 1
    assert MessageType.Emergency_End not in types  # the motors never restarted


def test_a_second_long_press_in_emergency_is_caught_and_only_a_said_reset_releases(
    board: EmulatorHandle
) -> None:
    """Safety: after a self-latch, a second long press takes the board from Emergency into
    Config with its motors restarted at the old setpoint and no watchdog (firmware.md 13);
    GetStatus answers 22 either way, so only the Config probe the link polls with in
    Emergency finds it. A reset looks the same on the wire: only the operator can say so."""
    with running_client(server_settings(board)) as client:
        to_run(client)
        drive(client)
        wait_for(lambda: board.emulator.setpoints[0] > 0.0, what="motion")
        with board.lock:
            board.emulator.press_user_button(long=True)
        wait_for(lambda: board.emulator.mode is Mode.EMERGENCY, timeout=10.0,
                 what="the first Emergency_Begin")
        wait_for(lambda: client.get("/api/state").json()["mode"] == "emergency",
                 what="the server to know it")
        with board.lock:
            board.emulator.press_user_button(long=True)  # out of Emergency, into Config
        wait_for(lambda: received_types(board).count(MessageType.Emergency_Begin) >= 2,
                 timeout=10.0, what="the probe to find Config and stop it again")
        wait_for(lambda: board.emulator.mode is Mode.EMERGENCY, what="Emergency again")
        caught = client.get("/api/state").json()
        with board.lock:
            board.emulator.power_cycle()  # the operator resets it: Config, motors off
        wait_for(lambda: received_types(board).count(MessageType.Emergency_Begin) >= 3,
                 timeout=5.0, what="the reset board found in Config and stopped too")
        before_unsaid = received_types(board).count(MessageType.Emergency_End)
        unsaid = client.post("/api/emergency", json={"active": False})
        after_unsaid = received_types(board).count(MessageType.Emergency_End)
        said = client.post("/api/emergency", json={"active": False, "board_reset": True})
        after = client.get("/api/state").json()
        with board.lock:
            mode, speeds = board.emulator.mode, board.emulator.wheel_speeds
            setpoints = board.emulator.setpoints
    assert caught["needs_reset"] == Hazard.LEFT_EMERGENCY_INTO_CONFIG.message
    assert caught["emergency"]["latched"] is True
    assert unsaid.status_code == 409 and unsaid.json()["board_reset_needed"] is True
    assert unsaid.json()["sent"] is False and after_unsaid == before_unsaid  # not on the wire
    assert said.status_code == 200, said.text
    assert after["mode"] == "config" and after["needs_reset"] is None
    assert after["emergency"]["latched"] is False
    assert mode is Mode.CONFIG and setpoints == (0.0, 0.0)  # reset: not driving
    assert max(abs(v) for v in speeds) < 1e-6


def test_uart_error_is_not_a_stop_the_zero_goes_out(board: EmulatorHandle) -> None:
    settings = server_settings(board, command_timeout=5.0)  # the command would hold 5 s
    with running_client(settings) as client:
        to_run(client)
        drive(client)
        wait_for(lambda: board.emulator.setpoints[0] > 0.0, what="motion")
        with board.lock:
            mark = len(board.emulator.received)
            board.emulator.trigger_uart_error(Result.Error_UART_Noise)
        wait_for(lambda: board.emulator.setpoints == (0.0, 0.0), what="the zero")
        time.sleep(0.2)
        with board.lock:
            later = [f.message for f in list(board.emulator.received)[mark:] if f.message]
            speeds = board.emulator.wheel_speeds
    velocities = [(m.linear, m.angular) for m in later if m.type is MessageType.Run_SetVelocity]
    assert (0.0, 0.0) in velocities  # sent after the type-0 frame
    after_zero = velocities[velocities.index((0.0, 0.0)):]
    assert all(v == (0.0, 0.0) for v in after_zero)  # the held command did not resume
    assert board.emulator.mode is Mode.RUN
    assert max(abs(s) for s in speeds) < 0.2  # slowing down, not driving on at 0.2 m/s


@pytest.fixture
def demo_client() -> Iterator[TestClient]:
    with TestClient(create_app(Settings(demo=True, viser=False, demo_in_process=True)),
                    base_url=BASE_URL) as client:
        controller = controller_of(client)
        wait_for(lambda: controller.link.ready and controller.mode.value == "config",
                 timeout=20.0, what="the demo up in Config")
        yield client


def test_demo_power_cycle_relearns_pushes_the_profile_and_moves_nothing(
    demo_client: TestClient
) -> None:
    client = demo_client
    handle = client.app.state.emulator  # type: ignore[attr-defined]
    to_run(client)
    drive(client)
    wait_for(lambda: handle.emulator.setpoints[0] > 0.0, what="motion")
    pushed = len(sent(handle, MessageType.Config_PID))
    response = client.post("/api/demo/power-cycle")
    state = client.get("/api/state").json()
    time.sleep(0.3)
    with handle.lock:
        types = [f.message for f in handle.emulator.received if f.message]
        speeds = handle.emulator.wheel_speeds
    last_push = max(i for i, m in enumerate(types) if m.type is MessageType.Config_PID)
    assert response.status_code == 200 and response.json()["mode"] == "config"
    assert state["mode"] == "config" and state["configured"] is True
    assert state["emergency"]["latched"] is False and state["needs_reset"] is None
    assert len(sent(handle, MessageType.Config_PID)) == pushed + 1  # the profile, afresh
    assert all(m.linear == 0.0 for m in types[last_push:]
               if m.type is MessageType.Run_SetVelocity)
    assert handle.emulator.mode is Mode.CONFIG and handle.emulator.setpoints == (0.0, 0.0)
    assert max(abs(v) for v in speeds) < 0.2  # coasting to a stop, not driven
    # Configure-then-Run works again afterwards.
    to_run(client)
    drive(client)
    wait_for(lambda: handle.emulator.setpoints[0] > 0.0, what="motion after the power cycle")


def test_demo_long_press_then_power_cycle_then_release_is_back_in_config(
    demo_client: TestClient
) -> None:
    client = demo_client
    handle = client.app.state.emulator  # type: ignore[attr-defined]
    to_run(client)
    drive(client)
    with handle.lock:
        handle.emulator.press_user_button(long=True)
    wait_for(lambda: client.get("/api/state").json()["emergency"]["latched"], timeout=10.0,
             what="the server's own e-stop")
    refused = client.post("/api/emergency", json={"active": False})
    cycled = client.post("/api/demo/power-cycle")
    release = client.post("/api/emergency", json={"active": False})
    state = client.get("/api/state").json()
    assert refused.status_code == 409
    assert cycled.status_code == 200
    assert release.status_code == 200, release.text
    assert state["mode"] == "config" and state["needs_reset"] is None
    assert state["emergency"] == {"active": False, "latched": False, "source": None}
    assert handle.emulator.mode is Mode.CONFIG


def test_run_unreachable_after_a_bad_led_config_says_reset(board: EmulatorHandle) -> None:
    """Another host stored LED voltage 0 and tried Run (firmware.md item 7): every later
    ModeChange_Run fails, even after a valid Config_LED; the server says a reset is needed."""
    with board.lock:
        board.emulator.feed(encode(ConfigLed(0.0, 12.0, 0.05, 200)))
        board.emulator.feed(encode(ModeChangeRun()))
    with running_client(server_settings(board)) as client:
        assert client.get("/api/state").json()["mode"] == "config"
        response = client.post("/api/mode", json={"mode": "run"})
        state = client.get("/api/state").json()
    assert response.status_code == 409 and response.json()["result"] == "Error_Hal"
    assert "cannot enter Run again until the board is reset" in response.json()["detail"]
    assert state["needs_reset"] == response.json()["detail"]
