"""Motion safety against the real emulator: watchdog inference, resume zero, vanished clients."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator

import httpx
import pytest
from fastapi.testclient import TestClient

from emulator import Mode
from emulator.transport import EmulatorHandle
from p3dx_web.safety.hazards import Hazard
from protocol import MessageType

from .conftest import controller_of, live_server, received_types, sent, server_settings, wait_for

TELEOP_CLIENT = """
import json, sys, time
from websockets.sync.client import connect
with connect(sys.argv[1]) as socket:
    print("connected", flush=True)
    while True:
        socket.send(json.dumps({"linear": 0.3, "angular": 0.0}))
        time.sleep(0.05)
"""


def test_watchdog_emergency_is_latched_and_resume_sends_zero(
    client: TestClient, board: EmulatorHandle
) -> None:
    controller = controller_of(client)
    assert client.post("/api/mode", json={"mode": "run"}).status_code == 200
    client.post("/api/velocity", json={"linear": 0.3, "angular": 0.0})
    wait_for(lambda: board.emulator.setpoints[0] > 0.0, what="motion")
    controller.link.pause()  # a silent host: the firmware watchdog (500 ms here) must fire
    wait_for(lambda: board.emulator.mode is Mode.EMERGENCY, timeout=5.0, what="watchdog")
    assert board.emulator.setpoints[0] > 0.0  # setpoints survive (firmware.md)
    controller.link.pause(False)
    wait_for(lambda: controller.mode.value == "emergency", what="emergency inferred")
    state = client.get("/api/state").json()
    # Status refused in Run: the server cannot tell the watchdog from the button's long press
    # (driving, no watchdog), so it sent Emergency_Begin and latched; the release is the same.
    assert state["emergency"] == {"active": True, "latched": True, "source": "firmware"}
    assert client.post("/api/velocity", json={"linear": 0.1, "angular": 0}).status_code == 409
    assert client.post("/api/emergency", json={"active": False}).json()["result"] == "Ok"
    assert board.emulator.mode is Mode.RUN
    assert board.emulator.setpoints == (0.0, 0.0)
    types = received_types(board)
    end = len(types) - 1 - types[::-1].index(MessageType.Emergency_End)
    assert types[end + 1] is MessageType.Run_SetVelocity
    assert client.get("/api/state").json()["mode"] == "run"


def test_estop_stays_latched_across_a_reconnect(
    client: TestClient, board: EmulatorHandle
) -> None:
    controller = controller_of(client)
    client.post("/api/mode", json={"mode": "run"})
    client.post("/api/emergency", json={"active": True})
    board.unplug()
    wait_for(lambda: not controller.link.connected, what="link down")
    board.replug()
    wait_for(lambda: controller.link.ready, what="link back")
    assert board.emulator.mode is Mode.EMERGENCY
    state = client.get("/api/state").json()
    assert state["mode"] == "emergency" and state["emergency"]["latched"] is True
    assert client.post("/api/velocity", json={"linear": 0.1, "angular": 0}).status_code == 409


def test_board_reset_while_unplugged_is_found_in_config_and_stopped(
    client: TestClient, board: EmulatorHandle
) -> None:
    """A reset and the button's long press (driving in Config) look alike after the link
    lost sight of the board in Run: Emergency_Begin, and the profile waits for a release
    that says the board was reset (tests/reliability/test_unplug.py goes on from here)."""
    controller = controller_of(client)
    client.post("/api/mode", json={"mode": "run"})
    board.unplug()
    wait_for(lambda: not controller.link.connected, what="link down")
    board.replug(reset=True)
    wait_for(lambda: controller.link.ready and controller.mode.value != "unknown", what="link")
    assert controller.mode.value == "emergency" and board.emulator.mode is Mode.EMERGENCY
    assert controller.model.hazard is Hazard.FOUND_IN_CONFIG
    assert sent(board, MessageType.Config_PID) == []  # the reset board: nothing while it may drive


@pytest.fixture
def teleop_process(board: EmulatorHandle) -> Iterator[tuple[str, subprocess.Popen[str]]]:
    """A live server in Run, and a separate teleop client process driving it."""
    with live_server(server_settings(board)) as url:
        wait_for(lambda: httpx.get(url + "/api/state").json()["mode"] == "config", what="up")
        assert httpx.post(url + "/api/mode", json={"mode": "run"}).status_code == 200
        ws_url = url.replace("http", "ws", 1) + "/ws/teleop"
        process = subprocess.Popen([sys.executable, "-c", TELEOP_CLIENT, ws_url],
                                   stdout=subprocess.PIPE, text=True)
        try:
            assert process.stdout is not None and process.stdout.readline().strip() == "connected"
            yield url, process
        finally:
            if process.poll() is None:
                os.kill(process.pid, signal.SIGKILL)
            process.wait(timeout=10)
            assert process.stdout is not None
            process.stdout.close()


@pytest.mark.parametrize("how", [signal.SIGKILL, signal.SIGSTOP])
def test_vanished_teleop_client_stops_the_wheels(
    teleop_process: tuple[str, subprocess.Popen[str]], board: EmulatorHandle, how: signal.Signals
) -> None:
    """SIGKILL: the socket closes; SIGSTOP: it stays open but silent (a hung tab)."""
    _, process = teleop_process
    wait_for(lambda: board.emulator.setpoints[0] > 0.1, what="the client driving")
    os.kill(process.pid, how)
    stopped = time.monotonic()
    wait_for(lambda: board.emulator.setpoints == (0.0, 0.0), timeout=5.0, what="zero")
    # Spec bound: within the command timeout (0.5 s) plus one poll (20 ms); generous margin
    # for a loaded machine.
    assert time.monotonic() - stopped < 0.5 + 0.02 + 1.0
    zero = sent(board, MessageType.Run_SetVelocity)[-1]
    assert (zero.linear, zero.angular) == (0.0, 0.0)
