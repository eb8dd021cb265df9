"""Foxglove live against the real emulator: viewing, control and who may control.

The client is `fox_client.FoxClient`, written from the protocol spec, not the server's code.
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import pytest
import websockets
from fastapi.testclient import TestClient

from emulator.transport import EmulatorHandle
from protocol import MessageType
from tests.web.conftest import controller_of, running_client, sent, server_settings, wait_for

from .fox_client import FoxClient

POLL_HZ = 50.0


@contextmanager
def fox_server(board: EmulatorHandle, **overrides: Any) -> Iterator[tuple[TestClient, str]]:
    """The app with Foxglove live on a free port; yields (API client, Foxglove URL)."""
    settings = server_settings(board, foxglove=True, foxglove_port=0, poll_hz=POLL_HZ,
                               **overrides)
    with running_client(settings) as client:
        yield client, client.app.state.foxglove_url  # type: ignore[attr-defined]


def to_run(client: TestClient, headers: dict[str, str] | None = None) -> None:
    response = client.post("/api/mode", json={"mode": "run"}, headers=headers or {})
    assert response.status_code == 200, response.text


def moving_setpoints(board: EmulatorHandle) -> bool:
    with board.lock:
        return any(abs(v) > 1e-6 for v in board.emulator.setpoints)


def nonzero_commands(board: EmulatorHandle) -> list[Any]:
    return [m for m in sent(board, MessageType.Run_SetVelocity) if m.linear or m.angular]


def drive(fox: FoxClient, seconds: float, linear: float = 0.3, rate: float = 20.0) -> None:
    """Publish Twists at rate for seconds, reading what the server sends meanwhile."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        fox.publish_twist(7, linear, 0.0)
        fox.pump(1.0 / rate)


def test_a_viewer_gets_pose_odometry_and_tf_at_the_poll_rate_with_foxglove_schemas(
        board: EmulatorHandle) -> None:
    with fox_server(board) as (client, url):
        to_run(client)
        fox = FoxClient.open(url)
        try:
            assert fox.server_info["op"] == "serverInfo"
            assert "clientPublish" not in fox.server_info["capabilities"]
            assert fox.channels["/pose"]["schemaName"] == "foxglove.PoseInFrame"
            assert fox.channels["/pose"]["encoding"] == "protobuf"
            assert fox.channels["/tf"]["schemaName"] == "foxglove.FrameTransform"
            assert fox.channels["/odometry"]["encoding"] == "json"
            assert fox.channels["/robot"]["schemaName"] == "foxglove.SceneUpdate"
            for subscription, topic in enumerate(("/pose", "/odometry", "/tf", "/robot",
                                                  "/link/counters")):
                fox.subscribe(topic, subscription)
            fox.pump(2.5)
        finally:
            fox.close()
    counts = [len(fox.data.get(s, [])) for s in range(3)]
    assert min(counts) >= 0.5 * POLL_HZ * 2.5, counts  # 2.5 s at 50 Hz, wide margin
    assert fox.data.get(3) and fox.data.get(4), "robot model and link counters"
    assert "rx_frames" in json.loads(fox.data[4][-1][1])
    odometry = [json.loads(payload) for _, payload in fox.data[1]]
    assert {"pose", "twist", "seq"} <= set(odometry[-1])
    assert [m["seq"] for m in odometry] == sorted(m["seq"] for m in odometry)
    times = [t for t, _ in fox.data[0]]
    assert times == sorted(times) and abs(times[-1] / 1e9 - time.time()) < 60


def test_the_teleop_panel_drives_and_unadvertising_stops_at_once(board: EmulatorHandle) -> None:
    with fox_server(board, foxglove_control=True) as (client, url):
        to_run(client)
        fox = FoxClient.open(url)
        try:
            assert "clientPublish" in fox.server_info["capabilities"]
            fox.advertise_twist(7)
            drive(fox, 1.0)
            assert moving_setpoints(board)
            assert controller_of(client).wire_command.source == "foxglove"
            fox.send({"op": "unadvertise", "channelIds": [7]})
            wait_for(lambda: not moving_setpoints(board), timeout=0.4,
                     what="zero after unadvertise (before the 0.5 s timeout)")
        finally:
            fox.close()


def test_a_client_that_disconnects_mid_drive_stops_the_robot(board: EmulatorHandle) -> None:
    with fox_server(board, foxglove_control=True) as (client, url):
        to_run(client)
        fox = FoxClient.open(url)
        fox.advertise_twist(7, schema="geometry_msgs/Twist")
        drive(fox, 0.6)
        assert moving_setpoints(board)
        fox.close()
        wait_for(lambda: not moving_setpoints(board), timeout=2.0, what="zero after disconnect")


def test_a_vanished_client_stops_the_robot_long_before_its_command_would_lapse(
        board: EmulatorHandle) -> None:
    """With a 5 s command timeout, only the disconnect itself can be what stops it."""
    with fox_server(board, foxglove_control=True, command_timeout=5.0) as (client, url):
        to_run(client)
        fox = FoxClient.open(url)
        fox.advertise_twist(7)
        drive(fox, 0.6)
        assert moving_setpoints(board)
        fox.close()
        wait_for(lambda: not moving_setpoints(board), timeout=1.0,
                 what="zero at the disconnect, not at the 5 s timeout")


@pytest.mark.parametrize("case", ["no --foxglove-control", "foreign origin", "no token"])
def test_control_is_refused_and_nothing_moves(board: EmulatorHandle, case: str) -> None:
    overrides: dict[str, Any] = {"foxglove_control": case != "no --foxglove-control"}
    headers: dict[str, str] = {}
    api_headers: dict[str, str] = {}
    if case == "foreign origin":
        headers["Origin"] = "http://evil.example"
    if case == "no token":
        overrides["token"] = "s3cret"
        api_headers["Authorization"] = "Bearer s3cret"
    with fox_server(board, **overrides) as (client, url):
        to_run(client, api_headers)
        fox = FoxClient.open(url, headers)
        try:
            assert "clientPublish" not in fox.server_info["capabilities"]
            assert "services" not in fox.server_info["capabilities"]
            fox.advertise_twist(7)
            drive(fox, 0.6)
            answer = fox.call("/p3dx/emergency_stop", 1, {"data": True})
        finally:
            fox.close()
        assert not controller_of(client).model.latch.latched
    assert nonzero_commands(board) == []
    assert "failure" in answer and "--foxglove-control" in answer["failure"]
    assert any(s["level"] == 2 and "control from Foxglove is off" in s["message"]
               for s in fox.statuses)


def test_with_the_token_control_is_allowed(board: EmulatorHandle) -> None:
    with fox_server(board, foxglove_control=True, token="s3cret") as (client, url):
        to_run(client, {"Authorization": "Bearer s3cret"})
        fox = FoxClient.open(url + "/?token=s3cret")
        try:
            assert "clientPublish" in fox.server_info["capabilities"]
            fox.advertise_twist(7)
            drive(fox, 0.6)
            assert moving_setpoints(board)
        finally:
            fox.close()


def test_private_needs_the_token_even_to_watch(board: EmulatorHandle) -> None:
    with fox_server(board, token="s3cret", private=True) as (_client, url):
        with pytest.raises(websockets.exceptions.InvalidStatus):
            FoxClient.open(url)
        fox = FoxClient.open(url, {"Authorization": "Bearer s3cret"})
        fox.close()
        assert fox.channels


def test_services_latch_and_release_the_emergency_stop(board: EmulatorHandle) -> None:
    with fox_server(board, foxglove_control=True) as (client, url):
        to_run(client)
        fox = FoxClient.open(url)
        try:
            assert {"/p3dx/emergency_stop", "/p3dx/run", "/p3dx/config"} <= set(fox.services)
            latched = fox.call("/p3dx/emergency_stop", 1, {"data": True})
            controller = controller_of(client)
            assert latched == {"success": True, "message": "Ok"}
            assert controller.model.latch.latched
            with board.lock:
                assert board.emulator.mode.name == "EMERGENCY"
            fox.advertise_twist(7)
            drive(fox, 0.5)
            assert nonzero_commands(board) == []  # latched: nothing moves
            released = fox.call("/p3dx/emergency_stop", 2, {"data": False})
            assert released["success"] and not controller.model.latch.latched
            bad = fox.call("/p3dx/emergency_stop", 3, {"data": "yes"})
            assert "failure" in bad
            config = fox.call("/p3dx/config", 4, {})
            assert not config["success"] and "cannot leave Run" in config["message"]
            assert fox.call("/p3dx/run", 5, {})["success"]  # already there: nothing sent
        finally:
            fox.close()


def test_parameters_set_in_config_and_refused_in_run_with_the_firmware_result(
        board: EmulatorHandle) -> None:
    with fox_server(board, foxglove_control=True) as (client, url):
        fox = FoxClient.open(url)
        try:
            fox.send({"op": "getParameters", "parameterNames": [], "id": "all"})
            fox.pump_until(lambda: any(t.get("id") == "all" for t in fox.texts), 5.0)
            names = {p["name"] for t in fox.texts if t.get("id") == "all"
                     for p in t["parameters"]}
            assert {"p3dx.robot.baseline", "p3dx.pid.left.proportional",
                    "p3dx.led.voltage_red"} <= names
            fox.send({"op": "setParameters", "id": "a",
                      "parameters": [{"name": "p3dx.pid.left.proportional", "value": 31000.0}]})
            fox.pump_until(lambda: any(t.get("id") == "a" for t in fox.texts), 5.0)
            assert controller_of(client).config.pid.left.proportional == 31000.0
            fox.send({"op": "setParameters", "id": "nan",
                      "parameters": [{"name": "p3dx.robot.baseline", "value": -1.0}]})
            fox.pump_until(lambda: any(t.get("id") == "nan" for t in fox.texts), 5.0)
            to_run(client)
            fox.send({"op": "setParameters", "id": "b",
                      "parameters": [{"name": "p3dx.pid.left.proportional", "value": 5.0}]})
            fox.pump_until(lambda: any(t.get("id") == "b" for t in fox.texts), 5.0)
        finally:
            fox.close()
        assert controller_of(client).config.pid.left.proportional == 31000.0
    messages = [s["message"] for s in fox.statuses]
    assert any("pid configuration accepted" in m for m in messages)
    assert any("robot configuration refused, nothing sent" in m for m in messages)
    assert any("refused by the firmware: Error_Command_NotAvailable" in m for m in messages)


def test_a_slow_teleop_panel_is_told_its_rate_and_the_setting(board: EmulatorHandle) -> None:
    with fox_server(board, foxglove_control=True) as (client, url):
        to_run(client)
        fox = FoxClient.open(url)
        try:
            fox.advertise_twist(7)
            for _ in range(3):
                fox.publish_twist(7, 0.2, 0.0)
                fox.pump(1.0)  # the panel's default: 1 Hz
        finally:
            fox.close()
    rate = [s["message"] for s in fox.statuses if "Publish rate" in s["message"]]
    assert rate and "Hz" in rate[0] and "command timeout" in rate[0]


def test_status_lines_say_what_stops_the_robot(board: EmulatorHandle) -> None:
    with fox_server(board) as (client, url):
        to_run(client)
        client.post("/api/emergency", json={"active": True})
        fox = FoxClient.open(url)
        try:
            fox.pump_until(lambda: any(s.get("id") == "estop" for s in fox.statuses), 5.0)
            client.post("/api/emergency", json={"active": False})
            fox.pump_until(lambda: any(t["op"] == "removeStatus" for t in fox.texts), 5.0)
        finally:
            fox.close()


def test_foxglove_input_cancels_a_motion_that_then_stays_stopped(board: EmulatorHandle) -> None:
    """Foxglove outranks motions: its input is a person taking over; when the panel lets go
    the motion must not resume (found by the second safety review)."""
    with fox_server(board, foxglove_control=True) as (client, url):
        to_run(client)
        assert client.post("/api/motion", json={"kind": "drive", "distance": 3.0}).status_code \
            == 202
        wait_for(lambda: moving_setpoints(board), what="the motion driving")
        fox = FoxClient.open(url)
        try:
            fox.advertise_twist(7)
            drive(fox, 0.5, linear=0.0)
            status = client.get("/api/motion").json()
            assert status["state"] == "cancelled" and "foxglove" in status["reason"], status
            fox.send({"op": "unadvertise", "channelIds": [7]})
            fox.pump(1.0)
        finally:
            fox.close()
        assert not moving_setpoints(board)


def test_one_foxglove_client_drives_at_a_time(board: EmulatorHandle) -> None:
    """A second Teleop panel is refused while the first drives, and its leaving does not cut
    the first one's drive; once the first stops, the second may drive. (A 5 s command
    timeout: on a loaded machine the first one's Twists may come 0.5 s apart, and its seat
    would then lapse by design.)"""
    with fox_server(board, foxglove_control=True, command_timeout=5.0) as (client, url):
        to_run(client)
        first, second = FoxClient.open(url), FoxClient.open(url)
        try:
            first.advertise_twist(7)
            second.advertise_twist(7)
            end = time.monotonic() + 1.0
            while time.monotonic() < end:  # both publish; only the first one's goes out
                first.publish_twist(7, 0.3, 0.0)
                second.publish_twist(7, -0.2, 0.0)
                first.pump(0.025)
                second.pump(0.025)
            reverse = [m for m in nonzero_commands(board) if m.linear < 0]
            second.send({"op": "unadvertise", "channelIds": [7]})
            drive(first, 0.4)
            assert moving_setpoints(board)  # the second one's leaving did not stop it
            first.send({"op": "unadvertise", "channelIds": [7]})
            wait_for(lambda: not moving_setpoints(board), timeout=1.0, what="zero")
            second.advertise_twist(8)
            end = time.monotonic() + 0.5
            while time.monotonic() < end:
                second.publish_twist(8, -0.2, 0.0)
                second.pump(0.05)
            taken = [m for m in nonzero_commands(board) if m.linear < 0]
        finally:
            first.close()
            second.close()
    assert reverse == []
    assert any("another Foxglove client is driving" in s["message"] for s in second.statuses)
    assert taken  # the seat was free again


def test_a_viewer_in_config_gets_the_held_pose_on_odometry_and_tf(board: EmulatorHandle) -> None:
    """No status answer in Config: /odometry still carries the host pose (stale, no twist) at
    the keeper's rate, and /tf the transform, so a fresh viewer has the robot at once."""
    with fox_server(board) as (client, url):
        assert controller_of(client).mode.value == "config"
        fox = FoxClient.open(url)
        try:
            fox.subscribe("/odometry", 0)
            fox.subscribe("/tf", 1)
            fox.pump_until(lambda: len(fox.data.get(0, [])) >= 3 and fox.data.get(1),
                           timeout=30.0)
        finally:
            fox.close()
    odometry = [json.loads(payload) for _, payload in fox.data[0]]
    assert all(m["stale"] is True and m["twist"] is None for m in odometry)
    assert all(m["pose"]["x"] == 0.0 and m["pose"]["y"] == 0.0 for m in odometry)
    stamps = [m["stamp"] for m in odometry]
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)
