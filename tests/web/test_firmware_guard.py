"""The server against what the stock firmware really does (firmware.md, "What the code really
does"): refusals before the wire, a board left needing a reset, the board leaving Run by
itself, the e-stop with the link down, the profile and the gains in force, first delta."""

from __future__ import annotations

import json

from fastapi.testclient import TestClient

from emulator import Mode
from emulator.transport import EmulatorHandle
from p3dx_web.safety.hazards import POWER_UP_GAINS as DEFAULT_GAINS
from protocol import DEFAULT_PID, MessageType

from .conftest import (
    controller_of,
    received_types,
    running_client,
    sent,
    server_settings,
    wait_for,
)

DEFAULT_GAINS_BODY = {name: {"proportional": DEFAULT_PID.left.proportional,
                             "integral": DEFAULT_PID.left.integral,
                             "derivative": DEFAULT_PID.left.derivative}
                      for name in ("left", "right", "cross")}


def to_run(client: TestClient) -> None:
    response = client.post("/api/mode", json={"mode": "run"})
    assert response.status_code == 200, response.text


def test_run_to_config_is_refused_before_the_wire(client: TestClient,
                                                   board: EmulatorHandle) -> None:
    to_run(client)
    response = client.post("/api/mode", json={"mode": "config"})
    body = response.json()
    assert response.status_code == 409
    assert body["sent"] is False
    assert "cannot leave Run without a reset" in body["detail"]
    assert "power-cycle" in body["detail"] and "--firmware fixed" in body["detail"]
    assert MessageType.ModeChange_Config not in received_types(board)
    assert board.emulator.mode is Mode.RUN
    assert client.get("/api/state").json()["firmware"] == "stock"


def test_estop_with_the_link_down_is_200_latched_and_sent_first_on_return(
    client: TestClient, board: EmulatorHandle
) -> None:
    to_run(client)
    controller = controller_of(client)
    board.unplug()
    wait_for(lambda: not controller.link.connected, what="link down")
    response = client.post("/api/emergency", json={"active": True})
    body = response.json()
    assert response.status_code == 200
    assert body["sent"] is False and body["result"] is None
    assert body["emergency"]["latched"] is True
    assert "first when the link returns" in body["detail"]
    with board.lock:
        mark = len(board.emulator.received)
    board.replug()
    wait_for(lambda: controller.link.ready, what="link back")
    with board.lock:
        first = next(f.message for f in list(board.emulator.received)[mark:] if f.message)
    assert first.type is MessageType.Emergency_Begin
    assert board.emulator.mode is Mode.EMERGENCY


def test_first_status_after_link_up_carries_no_delta(client: TestClient) -> None:
    with client.websocket_connect("ws://127.0.0.1:8000/ws/odometry") as odometry:
        to_run(client)
        first = json.loads(odometry.receive_text())
        second = json.loads(odometry.receive_text())
    assert first["delta_ms"] is None  # counted from the board's reset: not a time step
    assert isinstance(second["delta_ms"], int)


def test_profile_in_force_says_configured(client: TestClient) -> None:
    state = client.get("/api/state").json()
    assert state["configured"] is True and state["warnings"] == []
    to_run(client)
    answer = client.post("/api/velocity", json={"linear": 0.1, "angular": 0.0}).json()
    assert answer["configured"] is True and answer["warning"] is None


def test_power_up_gains_say_not_configured_to_move(board: EmulatorHandle) -> None:
    with running_client(server_settings(board, profile=None)) as client:
        unknown = client.get("/api/state").json()
        assert client.put("/api/config/pid", json=DEFAULT_GAINS_BODY).status_code == 200
        state = client.get("/api/state").json()
        to_run(client)
        answer = client.post("/api/velocity", json={"linear": 0.1, "angular": 0.0}).json()
    assert unknown["configured"] is None and unknown["warnings"]  # not set since found
    assert state["configured"] is False and DEFAULT_GAINS in state["warnings"]
    assert answer["result"] == "Ok"
    assert answer["configured"] is False and answer["warning"] == DEFAULT_GAINS


def test_found_in_emergency_at_start_a_release_into_config_needs_a_said_reset(
    board: EmulatorHandle
) -> None:
    """Found in Emergency with no history, the board may have left Run into Config before it
    (the long press): released into Config it is stopped again; released saying the board
    was reset, it gets its profile."""
    with board.lock:
        board.emulator.press_user_button()  # Emergency before the server starts (from Config)
    wait_for(lambda: board.emulator.mode is Mode.EMERGENCY, what="the button press")
    with running_client(server_settings(board)) as client:
        assert client.get("/api/state").json()["mode"] == "emergency"
        assert not sent(board, MessageType.Config_PID)
        unsaid = client.post("/api/emergency", json={"active": False})
        stopped = board.emulator.mode
        said = client.post("/api/emergency", json={"active": False, "board_reset": True})
        wait_for(lambda: controller_of(client).mode.value == "config", what="config")
        wait_for(lambda: client.get("/api/state").json()["configured"] is True,
                 what="the profile pushed")
    assert unsaid.status_code == 409 and unsaid.json()["board_reset_needed"] is True
    assert stopped is Mode.EMERGENCY
    assert said.status_code == 200, said.text
    assert len(sent(board, MessageType.Config_PID)) == 1


def test_power_cycle_is_404_outside_the_demo(client: TestClient) -> None:
    assert client.post("/api/demo/power-cycle").status_code == 404
