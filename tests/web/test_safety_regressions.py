"""Safety holes an independent review found, each driven through the real emulator."""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Iterator

import httpx
import pytest
from fastapi import FastAPI
from websockets.sync.client import connect

from emulator import Emulator, EmulatorConfig, Mode
from emulator.transport import EmulatorHandle, serve_pty
from p3dx_web.serving import serve_in_thread
from protocol import MessageType, RunSetVelocity

from .conftest import controller_of, running_client, sent, server_settings, wait_for


def setpoints(board: EmulatorHandle) -> tuple[float, float]:
    with board.lock:
        return board.emulator.setpoints


def board_mode(board: EmulatorHandle) -> Mode:
    with board.lock:
        return board.emulator.mode


@pytest.fixture
def served(board: EmulatorHandle) -> Iterator[tuple[str, FastAPI]]:
    """A live server in Run, and its app (to reach the link)."""
    with serve_in_thread(server_settings(board), thread_name="test-uvicorn", host="127.0.0.1",
                         port=0) as (url, app):
        wait_for(lambda: httpx.get(url + "/api/state").json()["mode"] == "config", what="up")
        assert httpx.post(url + "/api/mode", json={"mode": "run"}).status_code == 200
        yield url, app


@pytest.fixture
def base_url(served: tuple[str, FastAPI]) -> str:
    return served[0]


def test_button_long_press_after_the_driver_left_during_emergency_zeroes_the_setpoint(
    base_url: str, board: EmulatorHandle
) -> None:
    """Firmware keeps setpoints through Emergency; the long press restarts the motors."""
    with connect(base_url.replace("http", "ws", 1) + "/ws/teleop") as teleop:
        deadline = time.monotonic() + 0.6
        while time.monotonic() < deadline:
            teleop.send(json.dumps({"linear": 0.3, "angular": 0.0}))
            time.sleep(0.05)
        assert setpoints(board)[0] > 0.2
        with board.lock:
            board.emulator.press_user_button()  # short press: Emergency, setpoint kept
        wait_for(lambda: httpx.get(base_url + "/api/state").json()["mode"] == "emergency",
                 what="the server to see the Emergency")
    # The driver's tab closed while in Emergency; then someone holds the button. The server
    # latched that Emergency (it did not ask for it), so the board leaving it is stopped
    # again at once: zero, then Emergency_Begin.
    time.sleep(0.2)
    stops = len(sent(board, MessageType.Emergency_Begin))
    with board.lock:
        board.emulator.press_user_button(long=True)
    wait_for(lambda: len(sent(board, MessageType.Emergency_Begin)) > stops, timeout=5.0,
             what="Emergency_Begin again after the long press")
    wait_for(lambda: board_mode(board) is Mode.EMERGENCY and setpoints(board) == (0.0, 0.0),
             timeout=3.0, what="the board stopped again, its setpoint zero")
    state = httpx.get(base_url + "/api/state").json()
    assert state["mode"] == "emergency" and state["emergency"]["latched"] is True
    assert state["emergency"]["source"] == "firmware"


def test_a_zero_the_board_did_not_take_is_sent_again() -> None:
    """The expiry zero meets a line that corrupts every byte to the board: it must go again.

    The board keeps its 2 s watchdog here, so only the server can be what zeroes it."""
    board = serve_pty(Emulator(EmulatorConfig()))
    try:
        with running_client(server_settings(board)) as client:
            assert client.post("/api/mode", json={"mode": "run"}).status_code == 200
            assert client.post("/api/velocity",
                               json={"linear": 0.3, "angular": 0.0}).status_code == 200
            wait_for(lambda: setpoints(board)[0] > 0.25, what="the robot driving")
            with board.lock:
                board.to_board.corrupt_rate = 1.0  # answers Error_UART_Crc, takes nothing
            time.sleep(0.5 + 0.3)  # the command expires in here; its zero is refused
            assert setpoints(board)[0] > 0.25  # the board really did miss the zero
            with board.lock:
                board.to_board.corrupt_rate = 0.0
                cleared = len(board.emulator.received)
            wait_for(lambda: setpoints(board) == (0.0, 0.0), timeout=3.0,
                     what="the zero sent again")
            with board.lock:
                later = list(board.emulator.received)[cleared:]
                mode = board.emulator.mode
            zeros = [f for f in later if isinstance(f.message, RunSetVelocity)
                     and (f.message.linear, f.message.angular) == (0.0, 0.0)]
            assert zeros and mode is Mode.RUN  # the server zeroed it, not a watchdog
            wait_for(lambda: controller_of(client).wire_command.linear == 0.0,
                     what="the server to see its zero answered")
    finally:
        board.close()


def test_a_release_racing_a_newer_latch_leaves_the_latch(
    served: tuple[str, FastAPI], board: EmulatorHandle
) -> None:
    base_url, app = served
    assert httpx.post(base_url + "/api/emergency", json={"active": True}).status_code == 200
    answers: dict[str, int] = {}

    def post(name: str, active: bool) -> None:
        answers[name] = httpx.post(base_url + "/api/emergency", json={"active": active},
                                   timeout=10).status_code

    # Hold the link so the release's Emergency_End and the new latch's Emergency_Begin queue
    # up in that order, then let both through.
    state = httpx.get(base_url + "/api/state").json()
    assert state["emergency"]["latched"] is True
    app_link = app.state.controller.link
    app_link.pause(True)
    try:
        release = threading.Thread(target=post, args=("release", False))
        release.start()
        time.sleep(0.5)  # its Emergency_End is queued before the new latch's Emergency_Begin
        latch = threading.Thread(target=post, args=("latch", True))
        latch.start()
        time.sleep(0.2)
    finally:
        app_link.pause(False)
    release.join(10)
    latch.join(10)
    assert answers == {"release": 200, "latch": 200}
    state = httpx.get(base_url + "/api/state").json()
    assert state["emergency"]["latched"] is True
    assert board_mode(board) is Mode.EMERGENCY
    assert httpx.post(base_url + "/api/velocity",
                      json={"linear": 0.2, "angular": 0.0}).status_code == 409



def test_a_velocity_queued_before_the_estop_never_reaches_the_board(
    served: tuple[str, FastAPI], board: EmulatorHandle
) -> None:
    base_url, app = served
    answers: dict[str, int] = {}

    def post(name: str, path: str, body: dict[str, object]) -> None:
        answers[name] = httpx.post(base_url + path, json=body, timeout=10).status_code

    with board.lock:
        start = len(board.emulator.received)
    link = app.state.controller.link
    queue = link._queue
    link.pause(True)  # the link is busy: the command waits in the velocity slot
    try:
        command = threading.Thread(target=post, args=(
            "velocity", "/api/velocity", {"linear": 0.5, "angular": 0.0}))
        command.start()
        wait_for(lambda: queue._velocity is not None, 10.0, "the command in the velocity slot")
        estop = threading.Thread(target=post, args=("estop", "/api/emergency", {"active": True}))
        estop.start()
        wait_for(queue.urgent_waiting, 10.0, "the e-stop queued ahead of it")
    finally:
        link.pause(False)
    command.join(10)
    estop.join(10)
    assert answers["estop"] == 200 and answers["velocity"] != 200
    with board.lock:
        frames = list(board.emulator.received)[start:]
    moving = [f for f in frames if isinstance(f.message, RunSetVelocity) and f.message.linear]
    assert moving == []
    assert board_mode(board) is Mode.EMERGENCY and setpoints(board) == (0.0, 0.0)


# ---- found by the second independent review (each fails without its fix) ----


def test_an_estop_in_run_zeroes_the_setpoint_so_the_motors_button_cannot_restart_it(
        board: EmulatorHandle) -> None:
    """The firmware keeps its setpoint through Emergency; the board's motors button restarts
    the wheels at it. The server zeroes before Emergency_Begin, so nothing moves."""
    with running_client(server_settings(board)) as client:
        assert client.post("/api/mode", json={"mode": "run"}).status_code == 200
        assert client.post("/api/velocity", json={"linear": 0.3, "angular": 0.0}).is_success
        wait_for(lambda: board.emulator.setpoints != (0.0, 0.0), what="driving")
        assert client.post("/api/emergency", json={"active": True}).status_code == 200
        wait_for(lambda: board.emulator.mode.name == "EMERGENCY", what="emergency")
        with board.lock:
            assert board.emulator.setpoints == (0.0, 0.0)
            board.emulator.press_motors_button()
        time.sleep(0.5)
        with board.lock:
            assert board.emulator.setpoints == (0.0, 0.0)


def test_the_host_pose_cannot_be_reset_under_a_running_motion(board: EmulatorHandle) -> None:
    """A reset moves the frame the motion closes on: the robot would overshoot."""
    with running_client(server_settings(board)) as client:
        assert client.post("/api/mode", json={"mode": "run"}).status_code == 200
        assert client.post("/api/motion", json={"kind": "drive", "distance": 2.0}).status_code \
            == 202
        answer = client.post("/api/odometry/reset", json={"x": -0.2})
        assert answer.status_code == 409 and "motion" in answer.json()["detail"]
        assert client.delete("/api/motion").status_code == 200
        assert client.post("/api/odometry/reset").status_code == 200
