"""The demo's board in a process of its own: a real pty, truth and commands over a side channel;
a crash of that process is an unplugged board, never a hung server."""

from __future__ import annotations

import os
import time
from pathlib import Path

from p3dx_web.core.settings import Settings
from p3dx_web.demo.board import ChildBoard
from tests.recording.reading import finished, recorded_json
from tests.waiting import wait_for
from tests.web.conftest import controller_of, running_client
from tests.web.test_host_odometry import drive, run_mode


def test_the_demo_board_runs_in_its_own_process_and_its_truth_crosses_over() -> None:
    with running_client(Settings(demo=True, viser=False)) as client:
        board = client.app.state.demo  # type: ignore[attr-defined]
        assert isinstance(board, ChildBoard) and board.pid != os.getpid() and board.alive
        assert os.path.realpath(controller_of(client).link.url).startswith("/dev/pts/")
        run_mode(client)
        drive(client, 0.3, 0.0, 1.0, lossy=True)
        wait_for(lambda: getattr(board.truth.world(), "x", 0.0) > 0.1, 10.0, "the truth moving")
        state = client.get("/api/state").json()
        assert state["truth"]["x"] > 0.1 and state["drift"]["host"]["position"] < 0.05


def test_a_crashed_demo_board_is_an_unplugged_board_and_nothing_hangs() -> None:
    with running_client(Settings(demo=True, viser=False)) as client:
        board = client.app.state.demo  # type: ignore[attr-defined]
        controller = controller_of(client)
        board.kill()
        wait_for(lambda: not controller.link.connected, 10.0, "the link down")
        began = time.monotonic()
        response = client.post("/api/demo/power-cycle")
        assert response.status_code == 503, response.text
        assert "not running" in response.json()["detail"]
        assert time.monotonic() - began < 5.0, "the server waited on a dead board"
        board_input = client.post("/api/demo/board", json={"action": "dump"})
        assert board_input.status_code == 503, board_input.text
        state = client.get("/api/state").json()
        assert state["link"]["connected"] is False


def test_board_inputs_cross_into_the_board_process() -> None:
    with running_client(Settings(demo=True, viser=False)) as client:
        dump = client.post("/api/demo/board", json={"action": "dump"})
        assert dump.status_code == 200, dump.text
        assert dump.json()["board"]["mode"] == "config"
        battery = client.post("/api/demo/board", json={"action": "battery", "volts": 11.7})
        assert battery.json()["board"]["battery_volts"] == 11.7
        assert client.post("/api/demo/board", json={"action": "user-press"}).status_code == 200
        again = client.post("/api/demo/board", json={"action": "user-press"})
        assert again.status_code == 409 and "already down" in again.json()["detail"]


def test_the_demo_recording_holds_the_truth_from_the_board_process(tmp_path: Path) -> None:
    settings = Settings(demo=True, viser=False, record_dir=tmp_path)
    with running_client(settings) as client:
        assert client.post("/api/recording", json={"active": True}).json()["active"] is True
        run_mode(client)
        drive(client, 0.3, 0.0, 1.5, lossy=True)
        assert client.post("/api/recording", json={"active": False}).json()["active"] is False
        finished(client)
        [item] = client.get("/api/recordings").json()
        data = client.get(f"/api/recordings/{item['name']}").content
    truths = recorded_json(data, "/truth")
    assert len(truths) >= 2, "the truth every recorder period"
    assert max(t["x"] for t in truths) > 0.1, truths[-1]  # it moved with the robot
