"""Motions through the wire: the real server driving the real emulator over a pty.

Accuracy is checked twice: against the pose the server closes its loop on (the odometry
message's pose) and against the emulator's ground truth (its physical robot).
"""

from __future__ import annotations

import json
import math
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import pytest
from fastapi.testclient import TestClient

from emulator.transport import EmulatorHandle
from p3dx_web.core import events
from p3dx_web.core.schemas import MAX_DISTANCE
from p3dx_web.core.settings import Settings
from p3dx_web.odometry.host import repeats_counts
from protocol import MessageType

from .conftest import controller_of, running_client, sent, server_settings, wait_for

pytestmark = pytest.mark.slow
MOTION_TIMEOUT = 30.0
WS = "ws://127.0.0.1:8000"
"""The TestClient's own host: the access checks refuse any other."""


@dataclass
class Sample:
    """One odometry message and the emulator's ground truth at that moment."""

    pose: tuple[float, float, float]
    truth: tuple[float, float, float]
    command: tuple[float, float]
    motion: dict[str, Any] | None


@dataclass
class Recorder:
    """A bus listener keeping every odometry message with the ground truth beside it."""

    board: EmulatorHandle
    accepts: tuple[type[events.Event], ...] = (events.Odometry,)
    samples: list[Sample] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def on_event(self, event: events.Event) -> None:
        assert isinstance(event, events.Odometry)
        with self.board.lock:
            truth = self.board.emulator.ground_truth
        message = event.message
        pose = message["pose"]
        command = message["command"]
        with self.lock:
            self.samples.append(Sample((pose["x"], pose["y"], pose["theta"]),
                                       (truth.x, truth.y, truth.theta),
                                       (command["linear"], command["angular"]),
                                       message.get("motion")))

    def stop(self) -> None:
        pass

    def since(self, index: int) -> list[Sample]:
        with self.lock:
            return self.samples[index:]

    def __len__(self) -> int:
        with self.lock:
            return len(self.samples)


def truth(board: EmulatorHandle) -> tuple[float, float, float]:
    with board.lock:
        pose = board.emulator.ground_truth
    return pose.x, pose.y, pose.theta


def pose(client: TestClient) -> tuple[float, float, float]:
    p = client.get("/api/odometry").json()["pose"]
    return p["x"], p["y"], p["theta"]


def matched_settings(board: EmulatorHandle) -> Settings:
    """Server settings telling the reckoner the board's control rate and counting, as the
    demo does (a real robot's are the firmware's: the settings' defaults)."""
    physics = board.emulator.config
    return server_settings(board, control_hz=physics.control_hz,
                           repeated_counts=repeats_counts(physics))


@pytest.fixture
def rig(board: EmulatorHandle) -> Iterator[tuple[TestClient, Recorder]]:
    """A server on the board in Run mode, with a recorder on its event bus."""
    with running_client(matched_settings(board)) as client:
        recorder = Recorder(board)
        controller_of(client).bus.add_listener(recorder)
        assert client.post("/api/mode", json={"mode": "run"}).status_code == 200
        wait_for(lambda: len(recorder) > 5, what="odometry in Run")
        yield client, recorder


def start(client: TestClient, body: dict[str, Any]) -> str:
    answer = client.post("/api/motion", json=body)
    assert answer.status_code == 202, answer.text
    assert answer.json()["state"] == "running"
    return str(answer.json()["id"])


def finish(client: TestClient, timeout: float = MOTION_TIMEOUT) -> dict[str, Any]:
    """Wait for the motion to end, then for the robot to be at rest; its final status."""
    status = wait_for(lambda: (s := client.get("/api/motion").json())["state"] != "running"
                      and s, timeout=timeout, what="motion ended", interval=0.05)
    time.sleep(0.3)
    return dict(status)


def under_way(client: TestClient, progress: float) -> None:
    """Wait until the running motion has done `progress` of its way (generously, under load)."""
    wait_for(lambda: client.get("/api/motion").json()["progress"] > progress, timeout=15,
             what="motion under way")


def heading_error(a: float, b: float) -> float:
    return abs(math.remainder(a - b, math.tau))


def test_drive_one_metre(rig: tuple[TestClient, Recorder], board: EmulatorHandle) -> None:
    client, _ = rig
    x0, y0, _ = pose(client)
    tx0, ty0, _ = truth(board)
    start(client, {"kind": "drive", "distance": 1.0})
    status = finish(client)
    assert (status["state"], status["reason"]) == ("done", "arrived")
    x, y, _ = pose(client)
    tx, ty, _ = truth(board)
    assert math.hypot(x - x0, y - y0) == pytest.approx(1.0, abs=0.01)
    assert math.hypot(tx - tx0, ty - ty0) == pytest.approx(1.0, abs=0.01)
    assert status["remaining_distance"] < 0.01 and status["progress"] > 0.99


def test_drive_backwards_within_a_tighter_limit(rig: tuple[TestClient, Recorder]) -> None:
    client, recorder = rig
    x0 = pose(client)[0]
    mark = len(recorder)
    start(client, {"kind": "drive", "distance": -0.3, "max_linear": 0.2})
    status = finish(client)
    assert status["state"] == "done", status
    assert pose(client)[0] - x0 == pytest.approx(-0.3, abs=0.01)
    assert max(abs(s.command[0]) for s in recorder.since(mark)) <= 0.2 + 1e-6


def test_turn_a_quarter(rig: tuple[TestClient, Recorder], board: EmulatorHandle) -> None:
    client, _ = rig
    theta0 = pose(client)[2]
    truth0 = truth(board)[2]
    start(client, {"kind": "turn", "angle": math.pi / 2})
    status = finish(client)
    assert status["state"] == "done", status
    assert heading_error(pose(client)[2], theta0 + math.pi / 2) < math.radians(1)
    assert heading_error(truth(board)[2], truth0 + math.pi / 2) < math.radians(1)


def test_goto_a_pose(rig: tuple[TestClient, Recorder], board: EmulatorHandle) -> None:
    client, _ = rig
    start(client, {"kind": "goto", "x": 1.0, "y": 1.0, "theta": 0.0})
    status = finish(client)
    assert status["state"] == "done", status
    x, y, theta = pose(client)
    assert math.hypot(x - 1.0, y - 1.0) < 0.02 and heading_error(theta, 0.0) < math.radians(2)
    tx, ty, ttheta = truth(board)
    assert math.hypot(tx - 1.0, ty - 1.0) < 0.02 and heading_error(ttheta, 0.0) < math.radians(2)


def test_path_passes_each_waypoint(rig: tuple[TestClient, Recorder]) -> None:
    client, recorder = rig
    waypoints = [[0.8, 0.0], [0.8, 0.6], [0.2, 0.9], [0.0, 0.0]]
    mark = len(recorder)
    start(client, {"kind": "path", "waypoints": waypoints})
    status = finish(client, timeout=60)
    assert status["state"] == "done", status
    samples = recorder.since(mark)
    for (x, y), closest in zip(waypoints, status["closest"], strict=True):
        assert closest < 0.05
        assert min(math.hypot(s.pose[0] - x, s.pose[1] - y) for s in samples) < 0.05
        assert min(math.hypot(s.truth[0] - x, s.truth[1] - y) for s in samples) < 0.05


def test_state_changes_reach_teleop_and_odometry_streams(rig: tuple[TestClient, Recorder]
                                                         ) -> None:
    client, _ = rig
    with client.websocket_connect(WS + "/ws/teleop") as teleop, \
            client.websocket_connect(WS + "/ws/odometry") as odometry:
        motion_id = start(client, {"kind": "drive", "distance": 0.2})
        states = []
        while "done" not in states:
            message = teleop.receive_json()
            motion = message.get("motion") if message.get("type") == "state" else None
            if motion and motion["id"] == motion_id:
                states.append(motion["state"])
        assert states[0] == "running" and states[-1] == "done"
        while (json.loads(odometry.receive_text()).get("motion") or {}).get("state") != "done":
            pass


def quiet_after(recorder: Recorder, board: EmulatorHandle, seconds: float = 1.0) -> None:
    """Nothing moves: zero commanded and the true robot still for `seconds`."""
    before = truth(board)
    mark = len(recorder)
    time.sleep(seconds)
    after = truth(board)
    assert math.hypot(after[0] - before[0], after[1] - before[1]) < 0.002
    assert heading_error(after[2], before[2]) < 0.005
    assert all(s.command == (0.0, 0.0) for s in recorder.since(mark))


def test_teleop_input_cancels_and_the_motion_does_not_resume(
        rig: tuple[TestClient, Recorder], board: EmulatorHandle) -> None:
    client, recorder = rig
    start(client, {"kind": "drive", "distance": 3.0})
    under_way(client, 0.1)
    with client.websocket_connect(WS + "/ws/teleop") as teleop:
        teleop.send_json({"linear": 0.0, "angular": 0.0})  # a person takes the stick
        status = finish(client, timeout=5)
    assert (status["state"], status["reason"]) == ("cancelled", "teleop input took over")
    time.sleep(0.6)  # teleop's command has expired: nothing drives now
    quiet_after(recorder, board)


def test_estop_cancels_and_nothing_moves_after_release(
        rig: tuple[TestClient, Recorder], board: EmulatorHandle) -> None:
    client, recorder = rig
    start(client, {"kind": "drive", "distance": 3.0})
    under_way(client, 0.1)
    assert client.post("/api/emergency", json={"active": True}).status_code == 200
    status = client.get("/api/motion").json()
    assert (status["state"], status["reason"]) == ("cancelled", "emergency stop")
    time.sleep(0.5)
    assert client.post("/api/emergency", json={"active": False}).status_code == 200
    wait_for(lambda: client.get("/api/state").json()["mode"] == "run", what="back in Run")
    quiet_after(recorder, board)


def test_link_loss_fails_it(rig: tuple[TestClient, Recorder], board: EmulatorHandle) -> None:
    client, _ = rig
    start(client, {"kind": "drive", "distance": 3.0})
    under_way(client, 0.1)
    board.unplug()
    status = finish(client, timeout=5)
    assert status["state"] == "failed"
    assert any(word in status["reason"] for word in ("link", "odometry")), status


def test_a_mode_change_fails_it(rig: tuple[TestClient, Recorder], board: EmulatorHandle) -> None:
    """The board's user button puts it in Emergency: the mode changed under the motion. The
    server, seeing the board leave Run by itself, also latches its e-stop: whichever it sees
    first ends the motion, with the reason, and nothing drives on."""
    client, _ = rig
    start(client, {"kind": "turn", "angle": 20.0})
    under_way(client, 0.05)
    with board.lock:
        board.emulator.press_user_button()
    status = finish(client, timeout=5)
    assert status["state"] in ("failed", "cancelled"), status
    assert "mode" in status["reason"] or "emergency" in status["reason"], status
    with board.lock:
        assert board.emulator.setpoints == (0.0, 0.0) or board.emulator.mode.name == "EMERGENCY"
    ended = len(sent(board, MessageType.Run_SetVelocity))
    time.sleep(0.3)
    later = sent(board, MessageType.Run_SetVelocity)[ended:]
    assert all((m.linear, m.angular) == (0.0, 0.0) for m in later)  # nothing drove on


def test_a_second_motion_replaces_the_first(rig: tuple[TestClient, Recorder]) -> None:
    client, _ = rig
    first = start(client, {"kind": "drive", "distance": 3.0})
    under_way(client, 0.05)
    x0 = pose(client)[0]
    second = start(client, {"kind": "drive", "distance": -0.2})
    assert second != first
    status = finish(client)
    assert (status["id"], status["state"]) == (second, "done")
    # the second drive started while rolling forward: it ends 0.2 m behind where it began
    assert pose(client)[0] - x0 == pytest.approx(-0.2, abs=0.06)


def test_delete_cancels_and_zero_goes_out_at_once(rig: tuple[TestClient, Recorder],
                                                  board: EmulatorHandle) -> None:
    client, recorder = rig
    start(client, {"kind": "drive", "distance": 3.0})
    under_way(client, 0.1)
    answer = client.delete("/api/motion")
    assert answer.status_code == 200
    assert (answer.json()["state"], answer.json()["reason"]) == ("cancelled",
                                                                 "cancelled by a REST client")
    wait_for(lambda: _last_velocity(board) == (0.0, 0.0), timeout=1.0, what="zero sent")
    time.sleep(0.6)
    quiet_after(recorder, board)


def _last_velocity(board: EmulatorHandle) -> tuple[float, float]:
    last = sent(board, MessageType.Run_SetVelocity)[-1]
    return last.linear, last.angular


NAN_BODY = '{"kind": "drive", "distance": NaN}'
BAD_BODIES: dict[str, Any] = {
    "unknown kind": {"kind": "dance"},
    "no kind": {"distance": 1.0},
    "empty path": {"kind": "path", "waypoints": []},
    "waypoint of three": {"kind": "path", "waypoints": [[1.0, 0.0, 0.0]]},
    "huge drive": {"kind": "drive", "distance": 1e6},
    "drive past the bound": {"kind": "drive", "distance": MAX_DISTANCE + 1},
    "huge turn": {"kind": "turn", "angle": 1e9},
    "far goto": {"kind": "goto", "x": 1e4, "y": 0.0},
    "long path": {"kind": "path", "waypoints": [[90.0, 0.0], [-90.0, 0.0]]},
    "string distance": {"kind": "drive", "distance": "1"},
    "extra field": {"kind": "drive", "distance": 1.0, "speed": 2},
    "too fast": {"kind": "drive", "distance": 1.0, "max_linear": 1.0},
    "negative limit": {"kind": "turn", "angle": 1.0, "max_angular": -1.0},
}


def test_bad_bodies_are_refused_and_nothing_moves(rig: tuple[TestClient, Recorder],
                                                  board: EmulatorHandle) -> None:
    client, recorder = rig
    mark = len(recorder)
    before = truth(board)
    for name, body in BAD_BODIES.items():
        answer = client.post("/api/motion", json=body)
        assert answer.status_code == 422, (name, answer.text)
    answer = client.post("/api/motion", content=NAN_BODY,
                         headers={"content-type": "application/json"})
    assert answer.status_code == 422, answer.text
    assert client.get("/api/motion").status_code == 404  # none was started
    assert all(s.command == (0.0, 0.0) for s in recorder.since(mark))
    after = truth(board)
    assert math.hypot(after[0] - before[0], after[1] - before[1]) < 0.002


def test_refused_outside_run(board: EmulatorHandle) -> None:
    with running_client(server_settings(board)) as client:
        answer = client.post("/api/motion", json={"kind": "drive", "distance": 1.0})
        assert answer.status_code == 409
        assert client.get("/api/motion").status_code == 404
        # the link-up sequence's zero (a mode probe) is all that went out
        assert all((m.linear, m.angular) == (0.0, 0.0)
                   for m in sent(board, MessageType.Run_SetVelocity))


def test_an_odometry_reset_under_a_motion_is_refused(rig: tuple[TestClient, Recorder]) -> None:
    """A reset would move the frame the motion closes on (small ones would go unnoticed and
    the robot overshoot): refused, and the motion goes on undisturbed."""
    client, _ = rig
    start(client, {"kind": "drive", "distance": 0.5})
    under_way(client, 0.1)
    refused = client.post("/api/odometry/reset", json={"x": 5.0, "y": 0.0, "theta": 0.0})
    assert refused.status_code == 409
    assert finish(client)["state"] == "done"


def test_a_silent_board_fails_it(rig: tuple[TestClient, Recorder], board: EmulatorHandle) -> None:
    """Every byte lost both ways: no odometry, then a stalled link; it fails, it does not wait."""
    client, _ = rig
    start(client, {"kind": "drive", "distance": 3.0})
    under_way(client, 0.05)
    board.set_faults(drop_rate=1.0)
    try:
        status = finish(client, timeout=5)
    finally:
        board.set_faults(drop_rate=0.0)
    assert status["state"] == "failed"
    assert any(w in status["reason"] for w in ("odometry", "stalled", "link")), status


def test_motors_off_fails_it_for_no_progress(rig: tuple[TestClient, Recorder],
                                             board: EmulatorHandle) -> None:
    """The board's motors button cuts the motors: the motion gives up instead of pushing on."""
    client, _ = rig

    def hal_ms() -> int:
        with board.lock:
            return board.emulator.hal_ms

    # the firmware ignores a press within 200 ms (its HAL clock) of reset: wait past that
    wait_for(lambda: hal_ms() > 250, what="the board's clock past the motors button debounce")
    with board.lock:
        board.emulator.press_motors_button()
    start(client, {"kind": "drive", "distance": 1.0})
    status = finish(client, timeout=10)
    assert (status["state"], status["reason"]) == ("failed", "no progress for 3 s")
    assert status["elapsed"] == pytest.approx(3.0, abs=1.0)
