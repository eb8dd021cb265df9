"""The REST API against the real emulator on a pty: every endpoint, refusals, 422s, motion."""

from __future__ import annotations

import itertools
import math
import time

import pytest
from fastapi.testclient import TestClient

from emulator import Mode
from emulator.transport import EmulatorHandle
from protocol import MessageType

from .conftest import controller_of, sent, wait_for

ROBOT = {"baseline": 0.33, "wheel_circumference_left": 0.6, "wheel_circumference_right": 0.6,
         "ticks_per_revolution_left": 19150, "ticks_per_revolution_right": 19150}
LED = {"voltage_red": 11.0, "voltage_orange": 12.0, "voltage_hysteresis": 0.1,
       "update_period": 100}
GAINS = {"proportional": 1.0, "integral": 2.0, "derivative": 3.0}


def to_run(client: TestClient) -> None:
    response = client.post("/api/mode", json={"mode": "run"})
    assert response.status_code == 200, response.text
    assert response.json() == {"result": "Ok", "code": 0}


def drive(client: TestClient, linear: float, angular: float, seconds: float) -> None:
    """Renew a REST command every 0.1 s (faster than the 0.5 s timeout) for seconds."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        response = client.post("/api/velocity", json={"linear": linear, "angular": angular})
        assert response.status_code == 200, response.text
        time.sleep(0.1)


def test_health_info_and_docs(client: TestClient) -> None:
    assert client.get("/api/health").json()["status"] == "ok"
    info = client.get("/api/info").json()
    assert info["limits"] == {"max_linear": 0.75, "max_angular": 2.0}
    assert info["poll_hz"] == 50.0 and info["demo"] is False and info["token_required"] is False
    assert client.get("/docs").status_code == 200
    paths = client.get("/openapi.json").json()["paths"]
    assert {"/api/state", "/api/velocity", "/api/config/pid", "/api/emergency"} <= set(paths)


def test_state_in_config_after_the_profile(client: TestClient) -> None:
    state = client.get("/api/state").json()
    assert state["mode"] == "config"
    assert state["link"]["connected"] is True and state["link"]["tx_frames"] > 0
    assert state["config"]["robot"]["baseline"] == pytest.approx(0.33)
    assert state["emergency"] == {"active": False, "latched": False, "source": None}
    assert state["driver"] is None


def test_odometry_before_run_is_the_origin_held_and_stale(client: TestClient) -> None:
    odometry = client.get("/api/odometry").json()
    assert (odometry["pose"]["x"], odometry["pose"]["y"], odometry["pose"]["theta"]) == (
        0.0, 0.0, 0.0)
    assert odometry["stale"] is True and odometry["twist"] is None and odometry["age"] is None


def test_config_put_then_get_returns_accepted_values(
    client: TestClient, board: EmulatorHandle
) -> None:
    assert client.put("/api/config/robot", json=ROBOT).json() == ROBOT
    assert client.get("/api/config/robot").json() == ROBOT
    assert client.put("/api/config/led", json=LED).status_code == 200
    assert client.get("/api/config/led").json() == LED
    pid = {"left": GAINS, "right": GAINS, "cross": GAINS}
    assert client.put("/api/config/pid", json=pid).status_code == 200
    assert client.get("/api/config/pid").json() == pid
    assert sent(board, MessageType.Config_Robot)[-1].ticks_per_revolution_left == 19150


BAD_CONFIG = [
    ("/api/config/robot", {**ROBOT, "baseline": 0.0}),
    ("/api/config/robot", {**ROBOT, "wheel_circumference_left": -0.1}),
    ("/api/config/robot", {**ROBOT, "ticks_per_revolution_right": 0}),
    ("/api/config/robot", {**ROBOT, "ticks_per_revolution_left": 2**32}),
    ("/api/config/robot", {**ROBOT, "baseline": 1e39}),
    ("/api/config/robot", {**ROBOT, "baseline": "wide"}),
    ("/api/config/led", {**LED, "update_period": 0}),
    # Accepted by the firmware, but its LED init then refuses Run until a reset (item 7)
    ("/api/config/led", {**LED, "voltage_red": 0.0}),
    ("/api/config/led", {**LED, "voltage_orange": -1.0}),
    ("/api/config/led", {**LED, "voltage_red": 1e-46}),  # 0 as a float32
    ("/api/config/led", {**LED, "voltage_hysteresis": -0.01}),
    # Accepted, but stored as a negative i32 (item 12)
    ("/api/config/robot", {**ROBOT, "ticks_per_revolution_left": 2**31}),
    ("/api/config/robot", {**ROBOT, "ticks_per_revolution_right": 2**32 - 1}),
    ("/api/config/led", {**LED, "extra": 1}),
    ("/api/config/pid", {"left": GAINS, "right": GAINS}),
    ("/api/config/pid", {"left": GAINS, "right": GAINS, "cross": {**GAINS, "integral": 1e40}}),
]


@pytest.mark.parametrize(("path", "body"), BAD_CONFIG)
def test_bad_config_is_422_and_nothing_is_sent(
    client: TestClient, board: EmulatorHandle, path: str, body: dict[str, object]
) -> None:
    before = {k: len(sent(board, k)) for k in
              (MessageType.Config_Robot, MessageType.Config_LED, MessageType.Config_PID)}
    accepted = client.get(path).json()
    assert client.put(path, json=body).status_code == 422
    assert client.get(path).json() == accepted
    after = {k: len(sent(board, k)) for k in before}
    assert after == before


def test_non_finite_json_is_422(client: TestClient, board: EmulatorHandle) -> None:
    before = len(sent(board, MessageType.Config_LED))
    response = client.put("/api/config/led", content=b'{"voltage_red": NaN, "voltage_orange": 1,'
                          b' "voltage_hysteresis": 1, "update_period": 1}',
                          headers={"content-type": "application/json"})
    assert response.status_code == 422
    assert len(sent(board, MessageType.Config_LED)) == before


def test_config_in_run_is_409_with_the_firmware_result(client: TestClient) -> None:
    to_run(client)
    response = client.put("/api/config/robot", json=ROBOT)
    assert response.status_code == 409
    body = response.json()
    assert (body["result"], body["code"]) == ("Error_Command_NotAvailable", 22)
    assert "Config mode only" in body["detail"]  # and why (tests/web/test_wording.py)
    assert client.get("/api/config/robot").json()["wheel_circumference_left"] != 0.6


def test_mode_run_is_followed_by_zero_velocity(client: TestClient, board: EmulatorHandle) -> None:
    to_run(client)
    with board.lock:
        types = [f.message.type for f in board.emulator.received if f.message is not None]
    index = len(types) - 1 - types[::-1].index(MessageType.ModeChange_Run)
    assert types[index + 1] is MessageType.Run_SetVelocity
    zero = sent(board, MessageType.Run_SetVelocity)[-1]
    assert (zero.linear, zero.angular) == (0.0, 0.0)
    assert client.get("/api/state").json()["mode"] == "run"
    before = len(sent(board, MessageType.ModeChange_Run))
    again = client.post("/api/mode", json={"mode": "run"})  # the mode in force: idempotent
    assert again.status_code == 200
    assert again.json() == {"result": "Ok", "code": 0,
                            "note": "already in run mode; nothing sent"}
    assert len(sent(board, MessageType.ModeChange_Run)) == before


def test_velocity_outside_run_is_409_and_nothing_is_sent(
    client: TestClient, board: EmulatorHandle
) -> None:
    before = len(sent(board, MessageType.Run_SetVelocity))
    response = client.post("/api/velocity", json={"linear": 0.2, "angular": 0.0})
    assert response.status_code == 409
    assert response.json()["sent"] is False
    assert len(sent(board, MessageType.Run_SetVelocity)) == before


@pytest.mark.parametrize("body", [
    {"linear": 0.8, "angular": 0.0}, {"linear": 0.0, "angular": 2.5}, {"linear": 5.0, "angular": 0},
    {"linear": "fast", "angular": 0.0}, {"linear": 0.1}, {"linear": 0.1, "angular": 0, "x": 1},
])
def test_bad_velocity_is_422_and_nothing_is_sent(
    client: TestClient, board: EmulatorHandle, body: dict[str, object]
) -> None:
    to_run(client)
    before = len(sent(board, MessageType.Run_SetVelocity))
    time.sleep(0.1)
    assert client.post("/api/velocity", json=body).status_code == 422
    time.sleep(0.1)
    after = sent(board, MessageType.Run_SetVelocity)[before:]
    assert all((m.linear, m.angular) == (0.0, 0.0) for m in after)


def test_forward_grows_x_and_a_left_turn_is_ccw(client: TestClient) -> None:
    to_run(client)
    drive(client, 0.3, 0.0, 1.0)
    odometry = client.get("/api/odometry").json()
    assert odometry["pose"]["x"] > 0.1
    assert abs(odometry["pose"]["y"]) < 0.05
    assert odometry["frame_id"] == "odom" and odometry["child_frame_id"] == "base_link"
    drive(client, 0.0, 1.0, 1.0)
    turned = client.get("/api/odometry").json()
    # The board turns left (CCW positive): right wheel forward, left back (ticks since the
    # last status; the reported speed is one control tick's, 0 on about a third of them)...
    assert turned["ticks"]["right"] > 0 > turned["ticks"]["left"]
    # ...but its own heading moves only above ~7.3 rad/s (0.005 rad per 1465 Hz tick, firmware.md
    # item 3), so the board's theta stays put; the server's pose, from the ticks, turns.
    assert abs(turned["firmware"]["theta"]) < 0.05
    assert turned["pose"]["theta"] > 0.3
    q = turned["pose"]["orientation"]
    assert q["z"] == pytest.approx(math.sin(turned["pose"]["theta"] / 2))
    assert q["w"] == pytest.approx(math.cos(turned["pose"]["theta"] / 2))


def test_commands_on_the_wire_respect_limits_and_ramp(
    client: TestClient, board: EmulatorHandle
) -> None:
    to_run(client)
    start = len(sent(board, MessageType.Run_SetVelocity))
    drive(client, 0.75, 2.0, 0.6)
    wire = sent(board, MessageType.Run_SetVelocity)[start:]
    assert max(m.linear for m in wire) <= 0.75 + 1e-6
    assert max(m.angular for m in wire) <= 2.0 + 1e-6
    steps = [b.linear - a.linear for a, b in itertools.pairwise(wire)]
    assert max(steps) <= 1.0 * 0.1 + 1e-6  # accel 1 m/s², steps at most MAX_RAMP_DT apart


def test_rest_command_expires_to_zero(client: TestClient, board: EmulatorHandle) -> None:
    to_run(client)
    client.post("/api/velocity", json={"linear": 0.3, "angular": 0.0})
    wait_for(lambda: board.emulator.setpoints[0] > 0.0, what="motion")
    wait_for(lambda: board.emulator.setpoints == (0.0, 0.0), timeout=3.0, what="zero after expiry")
    assert controller_of(client).arbiter.active_source(time.monotonic()) is None


def test_emergency_latches_and_release_zeroes(client: TestClient, board: EmulatorHandle) -> None:
    to_run(client)
    drive(client, 0.3, 0.0, 0.3)
    response = client.post("/api/emergency", json={"active": True})
    assert response.status_code == 200
    assert response.json()["emergency"] == {"active": True, "latched": True, "source": "api"}
    assert board.emulator.mode is Mode.EMERGENCY
    assert client.post("/api/velocity", json={"linear": 0.2, "angular": 0}).status_code == 409
    assert client.post("/api/mode", json={"mode": "run"}).status_code == 409
    assert client.get("/api/state").json()["mode"] == "emergency"
    release = client.post("/api/emergency", json={"active": False})
    assert release.status_code == 200 and release.json()["result"] == "Ok"
    assert board.emulator.mode is Mode.RUN
    assert board.emulator.setpoints == (0.0, 0.0)
    state = client.get("/api/state").json()
    assert state["mode"] == "run" and state["emergency"]["latched"] is False


def test_link_down_is_503_and_back_up_sends_zero_first(
    client: TestClient, board: EmulatorHandle
) -> None:
    to_run(client)
    controller = controller_of(client)
    board.unplug()
    wait_for(lambda: not controller.link.connected, what="link down")
    assert client.post("/api/mode", json={"mode": "config"}).status_code == 503
    assert client.post("/api/velocity", json={"linear": 0.1, "angular": 0}).status_code == 503
    assert client.get("/api/state").json()["mode"] == "unknown"
    with board.lock:
        mark = len(board.emulator.received)
    board.replug()
    wait_for(lambda: controller.link.connected and controller.mode.value == "run",
             what="link back up in run")
    with board.lock:
        first = next(f.message for f in list(board.emulator.received)[mark:] if f.message)
    assert first.type is MessageType.Run_SetVelocity
    assert (first.linear, first.angular) == (0.0, 0.0)
    assert controller.link.stats.reconnects == 1
