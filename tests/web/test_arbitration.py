"""Two live sources on a real server and the real emulator: teleop outranks REST on the wire."""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Iterator

import httpx
import pytest
from websockets.sync.client import connect

from emulator.transport import EmulatorHandle
from protocol import RunSetVelocity

from .conftest import live_server, server_settings, wait_for

REST_SPEED = 0.2
TELEOP_SPEED = 0.4
TIMEOUT = 2.0
"""s: the command timeout. Long enough that a loaded machine's delay between the last teleop
message and the test's look at the state never lets teleop lapse first."""


@pytest.fixture
def base_url(board: EmulatorHandle) -> Iterator[str]:
    with live_server(server_settings(board, command_timeout=TIMEOUT)) as url:
        wait_for(lambda: httpx.get(url + "/api/state").json()["mode"] == "config", what="up")
        assert httpx.post(url + "/api/mode", json={"mode": "run"}).status_code == 200
        yield url


def wire_velocities(board: EmulatorHandle) -> list[tuple[int, float, float]]:
    """(index, board time, linear) of every SetVelocity the board has received."""
    with board.lock:
        frames = list(board.emulator.received)
    return [(i, f.time, f.message.linear) for i, f in enumerate(frames)
            if isinstance(f.message, RunSetVelocity)]


def received_count(board: EmulatorHandle) -> int:
    with board.lock:
        return len(board.emulator.received)


def test_teleop_wins_and_rest_resumes_only_after_teleop_expires(
    base_url: str, board: EmulatorHandle
) -> None:
    stop_rest = threading.Event()

    def rest_client() -> None:  # a program renewing its command faster than the timeout
        with httpx.Client(base_url=base_url) as client:
            while not stop_rest.is_set():
                client.post("/api/velocity", json={"linear": REST_SPEED, "angular": 0.0})
                time.sleep(0.1)

    rest = threading.Thread(target=rest_client, daemon=True)
    rest.start()
    try:
        wait_for(lambda: httpx.get(base_url + "/api/state").json()["command"]["source"] == "rest",
                 what="REST driving")
        with connect(base_url.replace("http", "ws", 1) + "/ws/teleop") as teleop:
            deadline = time.monotonic() + 1.0
            while True:
                teleop.send(json.dumps({"linear": TELEOP_SPEED, "angular": 0.0}))
                if time.monotonic() >= deadline:
                    break
                time.sleep(0.05)
            # Teleop goes silent (socket still open, like a hung tab): REST must wait.
            silent_from = received_count(board)
            state = httpx.get(base_url + "/api/state").json()["command"]
            assert state["source"] == "teleop"
            assert state["linear"] == pytest.approx(TELEOP_SPEED)
            wait_for(lambda: httpx.get(base_url + "/api/state").json()["command"]["source"]
                     == "rest", timeout=TIMEOUT + 8.0, what="REST again")
            time.sleep(0.2)
    finally:
        stop_rest.set()
        rest.join(timeout=5.0)
    wire = wire_velocities(board)
    before = [(t, v) for i, t, v in wire if i < silent_from]
    after = [(t, v) for i, t, v in wire if i >= silent_from]
    assert max(v for _, v in before) == pytest.approx(TELEOP_SPEED, abs=1e-6)
    rest_speed = pytest.approx(REST_SPEED, abs=1e-6)
    first_rest = next(i for i, (_, v) in enumerate(after) if v == rest_speed)
    held = after[:first_rest]
    assert held and all(v == pytest.approx(TELEOP_SPEED, abs=1e-6) for _, v in held)
    # Teleop held the wire until its timeout ran out (board clock; 50 Hz polls give ±20 ms)...
    held_for = after[first_rest][0] - before[-1][0]
    print(f"teleop held the wire {held_for:.3f} s after its last message")
    assert held_for >= TIMEOUT - 0.1
    # ...and the lower source took over without a stop in between: REST was live throughout.
    assert all(v > 0.0 for _, v in after[first_rest:])
