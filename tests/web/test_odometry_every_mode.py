"""Odometry in every mode: the host pose held (stale, no twist) when no status answer comes."""

from __future__ import annotations

from typing import Any

from fastapi.testclient import TestClient

from emulator.transport import EmulatorHandle
from tests.web.conftest import controller_of, running_client, server_settings, wait_for

WS = "ws://127.0.0.1:8000/ws/odometry"


def next_message(socket: Any, *, stale: bool) -> dict[str, Any]:
    """The next /ws/odometry message whose `stale` is as asked."""
    while True:
        message = socket.receive_json()
        if message["stale"] is stale:
            return dict(message)


def test_config_mode_serves_the_held_origin_and_a_reset_pose(client: TestClient) -> None:
    assert client.get("/api/state").json()["mode"] == "config"
    with client.websocket_connect(WS) as socket:
        held = next_message(socket, stale=True)
        assert held["pose"]["x"] == 0.0 and held["twist"] is None and held["age"] is None
        moved = client.post("/api/odometry/reset", json={"x": 1.5, "y": -0.5, "theta": 0.0})
        assert moved.status_code == 200, moved.text
        while held["pose"]["x"] != 1.5:  # the next held messages carry the new pose
            held = next_message(socket, stale=True)
    assert held["pose"]["y"] == -0.5 and held["firmware"] is None
    odometry = client.get("/api/odometry").json()
    assert odometry["stale"] is True and odometry["pose"]["x"] == 1.5
    state = client.get("/api/state").json()
    assert state["odometry"]["stale"] is True and state["odometry"]["twist"] is None
    assert state["odometry_age"] is None
    assert client.app.state.odometry_keeper.sent >= 2  # type: ignore[attr-defined]


def test_run_is_fresh_and_emergency_turns_stale_with_no_twist(client: TestClient) -> None:
    assert client.post("/api/mode", json={"mode": "run"}).status_code == 200
    driving = client.post("/api/velocity", json={"linear": 0.3, "angular": 0.0})
    assert driving.status_code == 200, driving.text
    wait_for(lambda: (client.get("/api/odometry").json()["twist"] or {}).get("linear", 0) > 0.1,
             what="the robot driving in the odometry")
    fresh = client.get("/api/odometry").json()
    assert fresh["stale"] is False and fresh["firmware"] is not None
    assert client.post("/api/emergency", json={"active": True}).status_code == 200
    # Three poll periods later, no status answer: stale, twist null, the last pose kept.
    wait_for(lambda: client.get("/api/state").json()["odometry"]["stale"],
             what="stale odometry in Emergency")
    state = client.get("/api/state").json()
    odometry = client.get("/api/odometry").json()
    with client.websocket_connect(WS) as socket:
        held = next_message(socket, stale=True)
    for message in (state["odometry"], odometry, held):
        assert message["twist"] is None and message["age"] is not None
        assert message["last_status"] is not None and message["firmware"] is not None
    assert odometry["pose"]["x"] > 0.0  # where it was


def test_a_silent_board_in_run_turns_stale_then_fresh_again(board: EmulatorHandle) -> None:
    with running_client(server_settings(board)) as client:
        assert client.post("/api/mode", json={"mode": "run"}).status_code == 200
        wait_for(lambda: client.get("/api/odometry").json()["stale"] is False, what="fresh")
        board.set_faults(drop_rate=1.0)
        try:
            wait_for(lambda: client.get("/api/odometry").json()["stale"], what="stale")
        finally:
            board.set_faults(drop_rate=0.0)
        wait_for(lambda: client.get("/api/odometry").json()["stale"] is False,
                 what="fresh again")
        assert controller_of(client).link.stats.timeouts >= 1
