"""The safety model's behaviours end to end, against the real emulator over a real pty
(issue 23): what the server latches by itself, what it says the board holds, the wheels that
do not follow, the configuration in force after a reset, one refusal everywhere."""

from __future__ import annotations

import time
from typing import Any

from fastapi.testclient import TestClient

from emulator import Mode
from emulator.transport import EmulatorHandle
from p3dx_web.safety.hazards import POWER_UP_GAINS, WHEELS_DO_NOT_FOLLOW, Hazard
from protocol import DEFAULT_PID, ConfigLed, MessageType, ModeChangeRun, encode

from .conftest import controller_of, running_client, sent, server_settings, wait_for

GAINS = {name: {"proportional": 2.0, "integral": 0.5, "derivative": 0.0}
         for name in ("left", "right", "cross")}


def to_run(client: TestClient) -> None:
    response = client.post("/api/mode", json={"mode": "run"})
    assert response.status_code == 200, response.text


def board_mode(board: EmulatorHandle) -> Mode:
    with board.lock:
        return board.emulator.mode


def setpoint(board: EmulatorHandle) -> float:
    with board.lock:
        return board.emulator.setpoints[0]


def next_event(socket: Any, kind: str, limit: int = 2000) -> dict[str, Any]:
    """The next event of kind on the teleop socket (state and history messages skipped)."""
    for _ in range(limit):
        message = socket.receive_json()
        if message.get("type") == "event" and message.get("kind") == kind:
            return dict(message)
    raise AssertionError(f"no {kind} event in {limit} messages")


def test_a_watchdog_emergency_after_a_link_cut_is_latched_by_the_server(
        board: EmulatorHandle) -> None:
    """Seen 3: after a cut the watchdog's Emergency was shown unlatched, with no event; the
    user button then put the board back in Run at the old setpoint and teleop could drive.
    The command holds for 10 s: with the default 0.5 s a loaded machine can let it lapse
    before the cut, and the server's own zero then reaches the board first (nothing held)."""
    with running_client(server_settings(board, command_timeout=10.0)) as client, \
            client.websocket_connect("ws://127.0.0.1:8000/ws/teleop") as teleop:
        to_run(client)
        assert client.post("/api/velocity", json={"linear": 0.3, "angular": 0}).status_code == 200
        wait_for(lambda: setpoint(board) > 0.299, what="the robot driving at 0.3 m/s")
        controller = controller_of(client)
        board.unplug()
        wait_for(lambda: not controller.link.connected, what="link down")
        wait_for(lambda: board_mode(board) is Mode.EMERGENCY, what="the board's watchdog")
        board.replug(reset=False)
        event = next_event(teleop, "estop_latched")
        wait_for(lambda: client.get("/api/state").json()["mode"] == "emergency",
                 what="the Emergency learnt")
        state = client.get("/api/state").json()
        refused = client.post("/api/velocity", json={"linear": 0.1, "angular": 0})
        # The board's user button takes it out of Emergency, back into Run at 0.3 m/s.
        stops = len(sent(board, MessageType.Emergency_Begin))
        with board.lock:
            board.emulator.press_user_button(long=True)
        wait_for(lambda: len(sent(board, MessageType.Emergency_Begin)) > stops, timeout=5.0,
                 what="Emergency_Begin again at once")
        wait_for(lambda: board_mode(board) is Mode.EMERGENCY and setpoint(board) == 0.0,
                 what="stopped again with its setpoint zero")
        again = client.get("/api/state").json()
        released = client.post("/api/emergency", json={"active": False})
        wait_for(lambda: client.get("/api/state").json()["mode"] == "run", what="run again")
        after = client.get("/api/state").json()
    assert event["message"] == Hazard.UNREQUESTED_EMERGENCY.message
    assert state["emergency"] == {"active": True, "latched": True, "source": "firmware"}
    assert state["blocker"]["code"] == "estop_latched"
    assert any("the board still holds 0.30 m/s" in w for w in state["warnings"])
    assert state["command"]["linear"] > 0.25  # the zero it refused is not shown as obeyed
    assert refused.status_code == 409 and refused.json()["reason"] == "estop_latched"
    assert again["emergency"]["latched"] is True and again["emergency"]["source"] == "firmware"
    assert again["board"]["hazard"]["code"] == Hazard.LEFT_EMERGENCY_WHILE_LATCHED.code
    assert released.status_code == 200, released.text
    assert after["emergency"]["latched"] is False and after["blocker"] is None
    assert after["board"]["setpoint"]["held"] == "zero"


def test_the_wheels_that_do_not_follow_are_said_in_state_event_and_answer(
        board: EmulatorHandle) -> None:
    """Seen 2: the motors button in Run stops the wheels; the server showed Run, command 0.3."""
    with running_client(server_settings(board)) as client, \
            client.websocket_connect("ws://127.0.0.1:8000/ws/teleop") as teleop:
        to_run(client)
        assert client.post("/api/velocity", json={"linear": 0.3, "angular": 0}).status_code == 200
        wait_for(lambda: client.get("/api/state").json()["board"]["wheels_follow"] is True,
                 what="the wheels following")
        # the firmware ignores a press within 200 ms (its HAL clock) of reset
        wait_for(lambda: board.emulator.hal_ms > 250, what="the board's clock past the debounce")
        with board.lock:
            board.emulator.press_motors_button()
        wait_for(lambda: not any(m.enabled for m in board.emulator.hardware.motors),
                 what="the motors switched off by the button")
        deadline = time.monotonic() + 10.0
        answer: dict[str, Any] = {}
        while time.monotonic() < deadline:  # the command is renewed, as a client would
            answer = client.post("/api/velocity", json={"linear": 0.3, "angular": 0}).json()
            if answer.get("warning") == WHEELS_DO_NOT_FOLLOW:
                break
            time.sleep(0.05)
        assert answer.get("warning") == WHEELS_DO_NOT_FOLLOW, answer
        event = next_event(teleop, "wheels_do_not_follow")
        state = client.get("/api/state").json()
    assert answer["warning"] == WHEELS_DO_NOT_FOLLOW and answer["driving"] is False
    assert event["message"] == WHEELS_DO_NOT_FOLLOW
    assert WHEELS_DO_NOT_FOLLOW in state["warnings"]
    assert state["board"]["wheels_follow"] is False and state["mode"] == "run"


def test_after_a_known_reset_the_power_up_configuration_is_in_force(
        board: EmulatorHandle) -> None:
    """Seen 4 and 5: after a reset the old values were shown; after a mere reconnect the
    gains were said unknown, "will not move"."""
    with running_client(server_settings(board, profile=None)) as client:
        assert client.put("/api/config/pid", json=GAINS).status_code == 200
        configured = client.get("/api/state").json()
        controller = controller_of(client)
        board.unplug()
        wait_for(lambda: not controller.link.connected, what="link down")
        board.replug(reset=False)
        wait_for(lambda: controller.link.ready and controller.mode.value == "config",
                 what="back in Config")
        reconnected = client.get("/api/state").json()
        to_run(client)
        board.unplug()
        wait_for(lambda: not controller.link.connected, what="link down")
        board.replug(reset=True)  # powered up afresh meanwhile: found in Config
        wait_for(lambda: controller.link.ready and controller.mode.value != "unknown",
                 what="back")
        wait_for(lambda: client.get("/api/state").json()["configured"] is False,
                 what="the power-up configuration in force")
        reset = client.get("/api/state").json()
        pid = client.get("/api/config/pid").json()
    assert configured["configured"] is True and not any("gains" in w
                                                        for w in configured["warnings"])
    assert reconnected["configured"] is True
    assert not any("gains" in w for w in reconnected["warnings"])
    assert reconnected["emergency"]["latched"] is False  # it was in Config: nothing to fear
    assert POWER_UP_GAINS in reset["warnings"]
    assert reset["board"]["hazard"]["code"] == Hazard.FOUND_IN_CONFIG.code
    assert reset["board"]["config_origin"]["pid"] == "defaults"
    assert pid["left"]["proportional"] == DEFAULT_PID.left.proportional


def test_motions_and_velocity_answer_the_same_refusal_when_the_board_needs_a_reset(
        board: EmulatorHandle) -> None:
    """With needs_reset set, POST /api/motion answered 202 and failed on its first step."""
    with board.lock:
        board.emulator.feed(encode(ConfigLed(0.0, 12.0, 0.05, 200)))
        board.emulator.feed(encode(ModeChangeRun()))
    with running_client(server_settings(board)) as client:
        assert client.post("/api/mode", json={"mode": "run"}).status_code == 409
        velocity = client.post("/api/velocity", json={"linear": 0.1, "angular": 0})
        motion = client.post("/api/motion", json={"kind": "drive", "distance": 0.5})
        calibration = client.post("/api/calibration/wheel-check",
                                  json={"distance": 0.5, "measure": "operator"})
        state = client.get("/api/state").json()
    assert velocity.status_code == motion.status_code == 409
    assert velocity.json()["reason"] == motion.json()["reason"] == "needs_reset"
    assert velocity.json()["detail"] == motion.json()["detail"] == state["needs_reset"]
    assert calibration.status_code == 409, calibration.text
    assert calibration.json()["reason"] == "needs_reset"
    assert state["blocker"]["code"] == "needs_reset"
