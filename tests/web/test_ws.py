"""WebSockets on a real uvicorn: odometry fan-out at the poll rate, teleop seat and messages."""

from __future__ import annotations

import asyncio
import itertools
import json
import time
from collections.abc import Iterator
from typing import Any

import httpx
import pytest
from websockets.exceptions import ConnectionClosed, InvalidStatus
from websockets.sync.client import ClientConnection, connect

from emulator.transport import EmulatorHandle
from p3dx_web.core.settings import Settings
from protocol import MessageType

from .conftest import live_server, sent, server_settings, wait_for


@pytest.fixture
def settings(board: EmulatorHandle) -> Settings:
    return server_settings(board)


@pytest.fixture
def base_url(settings: Settings) -> Iterator[str]:
    with live_server(settings) as url:
        wait_for(lambda: httpx.get(url + "/api/state").json()["mode"] == "config",
                 what="config mode")
        yield url


def ws(base_url: str, path: str) -> ClientConnection:
    return connect(base_url.replace("http", "ws", 1) + path, open_timeout=5, max_queue=None,
                   close_timeout=2)


def next_of_type(socket: ClientConnection, kind: str, timeout: float = 5.0) -> dict[str, Any]:
    """The next message of the given type (skipping others)."""
    deadline = time.monotonic() + timeout
    while True:
        message: dict[str, Any] = json.loads(socket.recv(timeout=deadline - time.monotonic()))
        if message.get("type") == kind:
            return message


def received_for(socket: ClientConnection, seconds: float) -> list[dict[str, Any]]:
    """Every message the socket gets in the next `seconds`."""
    messages = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        messages.append(json.loads(socket.recv(timeout=2)))
    return messages


def to_run(base_url: str) -> None:
    assert httpx.post(base_url + "/api/mode", json={"mode": "run"}).status_code == 200


def test_odometry_arrives_at_about_the_poll_rate(base_url: str) -> None:
    to_run(base_url)
    with ws(base_url, "/ws/odometry") as first, ws(base_url, "/ws/odometry") as second:
        messages = received_for(first, 1.0)
        other = json.loads(second.recv(timeout=2))
    # poll_hz is 50: a loaded machine may lose some, but far fewer than half.
    assert 25 <= len(messages) <= 60
    seqs = [m["seq"] for m in messages]
    assert seqs == sorted(seqs)
    assert set(messages[0]) >= {"stamp", "pose", "twist", "ticks", "delta_ms", "command"}
    assert messages[0]["command"] == {"linear": 0.0, "angular": 0.0,
                                      "source": messages[0]["command"]["source"]}
    assert "pose" in other


def test_max_hz_thins_one_clients_odometry_and_no_other(base_url: str) -> None:
    to_run(base_url)
    with ws(base_url, "/ws/odometry?max_hz=2") as thin, ws(base_url, "/ws/odometry") as full:
        thin_seqs = [message["seq"] for message in received_for(thin, 3.0)]
        full_seqs = []
        while True:  # what the full client got meanwhile, without waiting for more
            try:
                full_seqs.append(json.loads(full.recv(timeout=0))["seq"])
            except TimeoutError:
                break
    # 2 a second out of the poll's 50: the thin client skips messages between the ones it
    # gets, and gets at most a fifth of what the other one does (a tenth or less unloaded)
    assert len(thin_seqs) >= 3
    assert all(b - a >= 2 for a, b in itertools.pairwise(thin_seqs)), thin_seqs
    assert 5 * len(thin_seqs) <= len(full_seqs)
    assert full_seqs == sorted(full_seqs)  # the other client's stream, in order


def feed_after(puts: list[tuple[str, float]], max_hz: float, wait: float) -> list[str]:
    """What an `OdometryFeed` holds after these (message, loop time offset) puts and `wait`
    s more, on a real event loop (the held-back message goes out by the loop's timer)."""
    from p3dx_web.api.ws import OdometryFeed

    async def run() -> list[str]:
        loop = asyncio.get_running_loop()
        feed = OdometryFeed(max_hz)
        start = loop.time()
        for text, offset in puts:
            feed.put(text, start + offset)
        await asyncio.sleep(wait)
        taken = list(feed.backlog)
        feed.close()
        return taken

    return asyncio.run(run())


def test_a_thinned_feed_ends_on_the_newest_message() -> None:
    # 10 a second: "a" goes at once, "b" and "c" are held, and "c" (the newest) goes when the
    # period ends; nothing more comes, so nothing older than "c" stays the last word
    assert feed_after([("a", 0.0), ("b", 0.01), ("c", 0.02)], 10.0, 0.3) == ["a", "c"]
    # a closed feed sends nothing it held back
    from p3dx_web.api.ws import OdometryFeed

    async def closed() -> list[str]:
        loop = asyncio.get_running_loop()
        feed = OdometryFeed(10.0)
        feed.put("a", loop.time())
        feed.put("b", loop.time())
        feed.close()
        await asyncio.sleep(0.3)
        return list(feed.backlog)

    assert asyncio.run(closed()) == ["a"]


@pytest.mark.parametrize("rate", ["0.1", "2", "1000", "1e3"])
def test_max_hz_from_a_tenth_to_a_thousand_is_taken(base_url: str, rate: str) -> None:
    with ws(base_url, f"/ws/odometry?max_hz={rate}") as socket:
        assert "pose" in json.loads(socket.recv(timeout=5))


@pytest.mark.parametrize("rate", ["0", "0.05", "-5", "abc", "nan", "inf", "1001", "9" * 200])
def test_a_bad_max_hz_is_refused_with_a_reason(base_url: str, rate: str) -> None:
    to_run(base_url)
    with ws(base_url, "/ws/odometry") as other:
        with ws(base_url, f"/ws/odometry?max_hz={rate}") as socket, \
                pytest.raises(ConnectionClosed) as closed:
            socket.recv(timeout=5)
        # the refusal changed nothing for a client already there: its stream goes on
        seqs = [message["seq"] for message in received_for(other, 0.5)]
    assert closed.value.rcvd is not None and closed.value.rcvd.code == 1008
    assert "max_hz" in closed.value.rcvd.reason
    assert len(seqs) >= 2 and seqs == sorted(seqs)


def test_teleop_first_drives_second_watches_and_takes_over(base_url: str) -> None:
    with ws(base_url, "/ws/teleop") as a:
        state_a = next_of_type(a, "state")
        assert state_a["you_drive"] is True and state_a["mode"] == "config"
        with ws(base_url, "/ws/teleop") as b:
            state_b = next_of_type(b, "state")
            assert state_b["you_drive"] is False and state_b["driver"] == state_a["you"]
            b.send(json.dumps({"linear": 0.1, "angular": 0.0}))
            assert "driving" in next_of_type(b, "error")["message"]
            b.send(json.dumps({"type": "take_over"}))
            told = next_of_type(a, "state")
            while told["driver"] != state_b["you"]:
                told = next_of_type(a, "state")
            assert told["you_drive"] is False
            assert httpx.get(base_url + "/api/state").json()["driver"] == state_b["you"]


def test_teleop_state_names_who_latched_the_estop(base_url: str) -> None:
    with ws(base_url, "/ws/teleop") as page:
        me = next_of_type(page, "state")["you"]
        body = {"active": True, "client": me}
        assert httpx.post(base_url + "/api/emergency", json=body).status_code == 200
        told = next_of_type(page, "state")
        while not told["emergency"]:
            told = next_of_type(page, "state")
        assert told["emergency_source"] == f"page:{me}"
        assert httpx.post(base_url + "/api/emergency", json={"active": False}).status_code == 200
        while told["emergency"]:
            told = next_of_type(page, "state")
        assert told["emergency_source"] is None


BAD_MESSAGES = ["not json", "[1, 2]", '{"linear": NaN, "angular": 0}', '{"linear": 1e400, '
                '"angular": 0}', '{"linear": "fast", "angular": 0}', '{"linear": 0.1}',
                '{"linear": 0.9, "angular": 0}', '{"type": "take_over", "x": 1}', "x" * 5000]


def test_bad_teleop_messages_get_an_error_and_change_nothing(
    base_url: str, board: EmulatorHandle
) -> None:
    to_run(base_url)
    with ws(base_url, "/ws/teleop") as socket:
        next_of_type(socket, "state")
        for text in BAD_MESSAGES:
            socket.send(text)
            assert next_of_type(socket, "error")["message"]
        socket.send(b"\x01\x02")
        assert "binary" in next_of_type(socket, "error")["message"]
    wire = sent(board, MessageType.Run_SetVelocity)
    moving = [m for m in wire if (m.linear, m.angular) != (0, 0)]
    assert moving == []


def test_teleop_outside_run_is_refused(base_url: str, board: EmulatorHandle) -> None:
    with ws(base_url, "/ws/teleop") as socket:
        next_of_type(socket, "state")
        socket.send(json.dumps({"linear": 0.2, "angular": 0.0}))
        assert "Run" in next_of_type(socket, "error")["message"]
    assert sent(board, MessageType.Run_SetVelocity)[-1].linear == 0.0


def test_teleop_drives_and_state_follows_emergency(base_url: str, board: EmulatorHandle) -> None:
    to_run(base_url)
    with ws(base_url, "/ws/teleop") as socket:
        assert next_of_type(socket, "state")["mode"] == "run"
        for _ in range(10):
            socket.send(json.dumps({"linear": 0.3, "angular": 0.0}))
            time.sleep(0.05)
        assert board.emulator.setpoints[0] > 0.0
        assert httpx.get(base_url + "/api/state").json()["command"]["source"] == "teleop"
        httpx.post(base_url + "/api/emergency", json={"active": True})
        state = next_of_type(socket, "state")
        while not state["emergency"]:
            state = next_of_type(socket, "state")
        socket.send(json.dumps({"linear": 0.3, "angular": 0.0}))
        assert "emergency" in next_of_type(socket, "error")["message"]


def test_cross_origin_teleop_upgrade_and_post_are_refused(
    base_url: str, board: EmulatorHandle
) -> None:
    """The access middleware is wired into create_app (its rules are tested in test_access)."""
    evil = {"origin": "http://evil.example"}
    with pytest.raises(InvalidStatus, match="403"):
        connect(base_url.replace("http", "ws", 1) + "/ws/teleop", additional_headers=evil,
                open_timeout=5)
    before = len(sent(board, MessageType.ModeChange_Run))
    assert httpx.post(base_url + "/api/mode", json={"mode": "run"}, headers=evil).status_code == 403
    assert len(sent(board, MessageType.ModeChange_Run)) == before
    own = {"origin": base_url}
    assert httpx.post(base_url + "/api/mode", json={"mode": "run"}, headers=own).status_code == 200
