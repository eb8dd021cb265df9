"""Access on a real server over the real emulator: token, private reads, Host and Origin, sizes."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import httpx
import pytest
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

from emulator.transport import EmulatorHandle
from protocol import MessageType

from .conftest import live_server, sent, server_settings, wait_for

TOKEN = "t0ken-for-tests"
AUTH = {"Authorization": f"Bearer {TOKEN}"}


@contextmanager
def serving(board: EmulatorHandle, **overrides: object) -> Iterator[str]:
    """A live server on board with these settings, up and in Config."""
    with live_server(server_settings(board, **overrides)) as url:
        wait_for(lambda: httpx.get(url + "/api/health").status_code == 200, what="health")
        wait_for(lambda: httpx.get(url + "/api/state", headers=AUTH).json()["mode"] == "config",
                 what="config mode")
        yield url


@pytest.fixture
def token_url(board: EmulatorHandle) -> Iterator[str]:
    with serving(board, token=TOKEN) as url:
        yield url


@pytest.fixture
def private_url(board: EmulatorHandle) -> Iterator[str]:
    with serving(board, token=TOKEN, private=True) as url:
        yield url


def ws_url(base: str, path: str) -> str:
    return base.replace("http", "ws", 1) + path


def test_without_the_token_control_is_refused_and_nothing_is_sent(
    token_url: str, board: EmulatorHandle
) -> None:
    led_before = len(sent(board, MessageType.Config_LED))  # the link-up probe and profile
    refused = httpx.post(token_url + "/api/mode", json={"mode": "run"})
    wrong = httpx.post(token_url + "/api/mode", json={"mode": "run"},
                       headers={"Authorization": "Bearer nope"})
    assert (refused.status_code, wrong.status_code) == (401, 401)
    assert refused.headers["www-authenticate"] == "Bearer"
    assert httpx.put(token_url + "/api/config/led", json={
        "voltage_red": 11, "voltage_orange": 12, "voltage_hysteresis": 0.1, "update_period": 100,
    }).status_code == 401
    assert sent(board, MessageType.ModeChange_Run) == []
    assert len(sent(board, MessageType.Config_LED)) == led_before
    to_run(token_url)
    assert len(sent(board, MessageType.ModeChange_Run)) == 1
    assert httpx.post(token_url + f"/api/emergency?token={TOKEN}",
                      json={"active": True}).status_code == 200


def to_run(url: str) -> None:
    assert httpx.post(url + "/api/mode", json={"mode": "run"}, headers=AUTH).status_code == 200


def test_with_a_token_reading_stays_open(token_url: str) -> None:
    to_run(token_url)  # odometry flows in Run
    assert httpx.get(token_url + "/api/state").status_code == 200
    assert httpx.get(token_url + "/api/config/pid").status_code == 200
    with connect(ws_url(token_url, "/ws/odometry"), open_timeout=5) as socket:
        assert socket.recv(timeout=5)


def test_teleop_websocket_needs_the_token(token_url: str) -> None:
    with pytest.raises(InvalidStatus, match="403"):
        connect(ws_url(token_url, "/ws/teleop"), open_timeout=5)
    with connect(ws_url(token_url, f"/ws/teleop?token={TOKEN}"), open_timeout=5) as socket:
        first, second = (str(socket.recv(timeout=5)).replace('":"', '": "') for _ in "12")
        assert '"type": "history"' in first and '"type": "state"' in second


def test_private_server_refuses_anonymous_reads_but_not_health(private_url: str) -> None:
    to_run(private_url)
    assert httpx.get(private_url + "/api/state").status_code == 401
    assert httpx.get(private_url + "/openapi.json").status_code == 401
    assert httpx.get(private_url + "/api/health").status_code == 200
    assert httpx.get(private_url + "/api/state", headers=AUTH).status_code == 200
    with pytest.raises(InvalidStatus, match="403"):
        connect(ws_url(private_url, "/ws/odometry"), open_timeout=5)
    with connect(ws_url(private_url, f"/ws/odometry?token={TOKEN}"), open_timeout=5) as socket:
        assert socket.recv(timeout=5)


def test_dns_rebinding_host_is_refused(board: EmulatorHandle) -> None:
    """A page on evil.example that resolves to 127.0.0.1 is same-origin to itself: Host says no."""
    with serving(board) as url:
        rebound = {"host": "evil.example:8000", "origin": "http://evil.example:8000"}
        response = httpx.post(url + "/api/mode", json={"mode": "run"}, headers=rebound)
        assert response.status_code == 403
        with pytest.raises(InvalidStatus, match="403"):
            connect(ws_url(url, "/ws/teleop"), additional_headers=rebound, open_timeout=5)
        assert sent(board, MessageType.ModeChange_Run) == []


def test_listed_origin_may_control(board: EmulatorHandle) -> None:
    with serving(board, allow_origin=["http://ops.example:9000"]) as url:
        listed = {"origin": "http://ops.example:9000"}
        response = httpx.post(url + "/api/mode", json={"mode": "run"}, headers=listed)
        assert response.status_code == 200
        other = {"origin": "http://ops.example:9001"}
        assert httpx.post(url + "/api/emergency", json={"active": True},
                          headers=other).status_code == 403


def test_oversized_body_is_refused_before_the_wire(token_url: str, board: EmulatorHandle) -> None:
    padding = "x" * (100 * 1024)
    body = '{"mode": "run", "pad": "' + padding + '"}'
    response = httpx.post(token_url + "/api/mode", content=body, headers={
        **AUTH, "content-type": "application/json"})
    assert response.status_code == 413

    def chunks() -> Iterator[bytes]:
        yield body.encode()

    streamed = httpx.post(token_url + "/api/mode", content=chunks(), headers={
        **AUTH, "content-type": "application/json"})
    assert streamed.status_code == 413
    assert sent(board, MessageType.ModeChange_Run) == []
