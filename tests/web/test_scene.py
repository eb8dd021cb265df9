"""The viser scene against a real `viser.ViserServer` on loopback, with a real websocket client."""

from __future__ import annotations

import math
import threading
import time
import urllib.request
from collections.abc import Callable, Iterator
from typing import Any

import msgspec
import numpy as np
import pytest
import viser
import zstandard
from websockets.sync.client import ClientConnection, connect
from websockets.sync.connection import Connection

from p3dx_web.scene.trail import PoseTrail
from p3dx_web.scene.viser_scene import BODY_SIZE, TRUTH_LABEL, TRUTH_OPACITY, RobotScene
from tests.waiting import wait_for

WAIT = 10.0  # generous upper bound for the viser thread to act on a message; not a threshold


class VirtualClock:
    """A monotonic clock the test advances by hand."""

    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def wait_until(condition: Callable[[], bool], what: str) -> None:
    """Poll until `condition()` holds; fail naming `what` after WAIT seconds."""
    wait_for(condition, WAIT, what)


@pytest.fixture
def server() -> Iterator[viser.ViserServer]:
    threads_before = set(threading.enumerate())
    viser_server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield viser_server
    viser_server.stop()
    wait_until(lambda: not (set(threading.enumerate()) - threads_before), "viser threads to end")


@pytest.fixture
def clock() -> VirtualClock:
    return VirtualClock()


def scene_node(server: viser.ViserServer, name: str) -> Any:
    """The live handle viser holds for a node name, or None (viser has no public lookup)."""
    return server.scene._handle_from_node_name.get(name)


def gui_uuid(handle: Any) -> str:
    """The id a browser names a GUI element by (viser keeps it private)."""
    return str(handle._impl.uuid)


def viser_client(server: viser.ViserServer) -> ClientConnection:
    """A websocket client speaking viser's subprotocol, as the browser does."""
    return connect(f"ws://127.0.0.1:{server.get_port()}",
                   subprotocols=[f"viser-v{viser.__version__}"])  # type: ignore[list-item]


def send(ws: Connection, message_type: str, **fields: object) -> None:
    """One client → server viser message (msgpack with a "type" key)."""
    ws.send(msgspec.msgpack.encode({"type": message_type, **fields}))


def test_robot_is_pioneer_sized_and_frame_follows_the_pose(
    server: viser.ViserServer, clock: VirtualClock,
) -> None:
    scene = RobotScene(server, show_truth=False, clock=clock)
    body = scene_node(server, "/odometry/robot/body")
    assert tuple(body.dimensions) == pytest.approx(BODY_SIZE)
    for side in ("left", "right"):
        wheel = scene_node(server, f"/odometry/robot/wheel_{side}")
        assert wheel.radius * 2 == pytest.approx(0.195)
        assert (wheel.position[1] > 0) == (side == "left")  # REP-103: +y is left
    heading = scene_node(server, "/odometry/robot/heading").points[0]
    assert heading[1][0] > heading[0][0] and heading[1][1] == heading[0][1]  # points along +x

    scene.update_pose(1.5, -0.5, math.pi / 2)
    frame = scene.odometry.frame
    np.testing.assert_allclose(frame.position, (1.5, -0.5, 0.0))
    np.testing.assert_allclose(frame.wxyz, (math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)))
    assert scene_node(server, "/odometry/robot/body") is body  # moved, not re-created


def test_frame_updates_are_throttled_and_flush_sends_the_latest(
    server: viser.ViserServer, clock: VirtualClock,
) -> None:
    scene = RobotScene(server, show_truth=False, max_frame_rate=30.0, clock=clock)
    frame = scene.odometry.frame
    scene.update_pose(1.0, 0.0, 0.0)
    scene.update_pose(2.0, 0.0, 0.0)  # same virtual instant: held back
    np.testing.assert_allclose(frame.position, (1.0, 0.0, 0.0))
    clock.now += 0.04  # two 50 Hz polls later: past the 1/30 s period
    scene.update_pose(3.0, 0.0, 0.0)
    np.testing.assert_allclose(frame.position, (3.0, 0.0, 0.0))
    scene.update_pose(4.0, 0.0, -1.0)
    scene.flush()
    np.testing.assert_allclose(frame.position, (4.0, 0.0, 0.0))
    np.testing.assert_allclose(frame.wxyz, (math.cos(-0.5), 0, 0, math.sin(-0.5)))


def drive_line(scene: RobotScene, clock: VirtualClock, start: float, count: int,
               step: float = 0.05) -> None:
    """Feed `count` poses along +x at 50 Hz virtual time."""
    for i in range(count):
        clock.now += 0.02
        scene.update_pose(start + i * step, 0.0, 0.0)


def test_trail_chunks_reach_viser_and_completed_chunks_are_left_alone(
    server: viser.ViserServer, clock: VirtualClock,
) -> None:
    scene = RobotScene(server, show_truth=False, clock=clock,
                       trail_factory=lambda: PoseTrail(chunk_size=10, max_chunks=100))
    view = scene.odometry.trail_view
    drive_line(scene, clock, 0.0, 25)
    scene.flush()
    assert scene.trail.point_count == 25
    assert sorted(view.chunk_handles) == scene.trail.chunk_ids == [0, 1, 2]
    for chunk_id, handle in view.chunk_handles.items():
        np.testing.assert_allclose(handle.points, scene.trail.chunk_segments(chunk_id, view.z))
        assert scene_node(server, view.node_name(chunk_id)) is handle
    completed = dict(view.chunk_handles)
    drive_line(scene, clock, 1.25, 3)
    scene.flush()
    assert view.chunk_handles[0] is completed[0] and view.chunk_handles[1] is completed[1]
    assert view.chunk_handles[2] is not completed[2]  # only the newest was re-sent
    assert len(view.chunk_handles[2].points) == 7  # 8 points: 1 shared + 7 new


def test_trail_length_is_bounded_in_the_scene(
    server: viser.ViserServer, clock: VirtualClock,
) -> None:
    scene = RobotScene(server, show_truth=False, clock=clock,
                       trail_factory=lambda: PoseTrail(chunk_size=5, max_chunks=2))
    drive_line(scene, clock, 0.0, 60)
    scene.flush()
    view = scene.odometry.trail_view
    kept = scene.trail.chunk_ids
    assert len(kept) == 2 and sorted(view.chunk_handles) == kept
    trail_nodes = [n for n in server.scene._handle_from_node_name if "/trail/chunk_" in n]
    assert sorted(trail_nodes) == sorted(view.node_name(c) for c in kept)
    for chunk_id, handle in view.chunk_handles.items():
        assert scene_node(server, view.node_name(chunk_id)) is handle
        np.testing.assert_allclose(handle.points, scene.trail.chunk_segments(chunk_id, view.z))
    # viser's replay record for late joiners stays bounded: no removal per dropped chunk.
    buffered = server._websock_server.get_message_buffer().message_from_id.values()
    assert sum(type(m).__name__ == "RemoveSceneNodeMessage" for m in buffered) <= 2


def test_clear_trail_removes_the_chunks_and_keeps_the_robot(
    server: viser.ViserServer, clock: VirtualClock,
) -> None:
    scene = RobotScene(server, show_truth=True, clock=clock)
    drive_line(scene, clock, 0.0, 30)
    for i in range(30):
        scene.update_truth(i * 0.05, 0.01 * i, 0.0)
    scene.flush()
    assert scene.odometry.trail_view.chunk_handles and scene.truth is not None
    assert scene.truth.trail_view.chunk_handles
    scene.clear_trail()
    assert scene.trail.point_count == 0 and scene.truth.trail_view.trail.point_count == 0
    assert not scene.odometry.trail_view.chunk_handles
    assert not scene.truth.trail_view.chunk_handles
    assert not [n for n in server.scene._handle_from_node_name if "/trail/chunk_" in n]
    np.testing.assert_allclose(scene.odometry.frame.position, (29 * 0.05, 0.0, 0.0))
    drive_line(scene, clock, 2.0, 3)
    scene.flush()
    assert scene.trail.point_count == 3  # the trail starts again where the robot is


def test_demo_mode_draws_a_translucent_ground_truth(
    server: viser.ViserServer, clock: VirtualClock,
) -> None:
    scene = RobotScene(server, show_truth=True, clock=clock)
    assert scene.truth is not None
    assert scene_node(server, "/truth/robot/body").opacity == pytest.approx(TRUTH_OPACITY)
    assert scene_node(server, "/odometry/robot/body").opacity is None  # odometry is opaque
    scene.update_pose(1.0, 0.0, 0.0)
    scene.update_truth(1.1, 0.2, 0.3)
    np.testing.assert_allclose(scene.truth.frame.position, (1.1, 0.2, 0.0))
    np.testing.assert_allclose(scene.odometry.frame.position, (1.0, 0.0, 0.0))
    scene.set_truth_visible(False)
    assert not scene.truth.frame.visible and not scene.truth.trail_view.root.visible
    scene.set_trail_visible(False)
    scene.set_truth_visible(True)
    assert scene.truth.frame.visible and not scene.truth.trail_view.root.visible
    assert not scene.odometry.trail_view.root.visible


def test_the_scene_starts_close_following_the_robot_and_explains_the_ghost(
    server: viser.ViserServer, clock: VirtualClock,
) -> None:
    scene = RobotScene(server, show_truth=True, clock=clock)
    assert scene.follow_robot  # on from the start
    offset = np.array(server.initial_camera.position) - np.array(server.initial_camera.look_at)
    # Two seconds at half the default top speed (0.75 m) must be a good part of the view:
    # with viser's ~50° field of view that needs the camera within about 2 m.
    assert float(np.linalg.norm(offset)) < 2.0
    label = scene_node(server, "/truth/robot/label")
    assert label is not None and label.text == TRUTH_LABEL  # moves with the ghost
    assert scene.legend is not None and "Red ghost" in scene.legend.content
    plain = RobotScene(viser.ViserServer(host="127.0.0.1", port=0, verbose=False),
                       show_truth=False, clock=clock)
    try:
        assert plain.legend is None  # no ghost, nothing to explain
    finally:
        plain.server.stop()


def test_without_truth_there_is_no_second_robot(
    server: viser.ViserServer, clock: VirtualClock,
) -> None:
    scene = RobotScene(server, show_truth=False, clock=clock)
    scene.update_truth(1.0, 1.0, 1.0)  # ignored
    assert scene.truth is None and scene.truth_checkbox is None
    assert not [n for n in server.scene._handle_from_node_name if n.startswith("/truth")]


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_pose_is_refused_and_changes_nothing(
    server: viser.ViserServer, clock: VirtualClock, bad: float,
) -> None:
    scene = RobotScene(server, show_truth=True, clock=clock)
    scene.update_pose(1.0, 2.0, 0.5)
    for update in (scene.update_pose, scene.update_truth):
        with pytest.raises(ValueError, match="finite"):
            update(bad, 0.0, 0.0)
        with pytest.raises(ValueError, match="finite"):
            update(0.0, 0.0, bad)
    scene.flush()
    np.testing.assert_allclose(scene.odometry.frame.position, (1.0, 2.0, 0.0))
    assert scene.trail.point_count == 1


def decode_window(raw: bytes) -> list[dict[str, Any]]:
    """The messages in one server → client window (zstd-compressed msgpack, then raw buffers)."""
    size, compressed_size = (int.from_bytes(raw[i:i + 8], "little") for i in (0, 8))
    inner = zstandard.ZstdDecompressor().decompress(raw[16:16 + compressed_size],
                                                    max_output_size=size)
    messages: list[dict[str, Any]] = msgspec.msgpack.decode(inner)["messages"]
    return messages


def receive_until(ws: Connection, wanted: Callable[[dict[str, Any]], bool],
                  what: str) -> dict[str, Any]:
    """Read windows until one carries a message `wanted` accepts; fail naming `what`."""
    deadline = time.monotonic() + WAIT
    while time.monotonic() < deadline:
        try:
            raw = ws.recv(timeout=max(deadline - time.monotonic(), 0.01))
        except TimeoutError:
            break
        assert isinstance(raw, bytes)
        for message in decode_window(raw):
            if wanted(message):
                return message
    pytest.fail(f"the client never received {what}")


def test_a_websocket_client_is_served_the_scene(
    server: viser.ViserServer, clock: VirtualClock,
) -> None:
    scene = RobotScene(server, show_truth=False, clock=clock)
    with urllib.request.urlopen(f"http://127.0.0.1:{server.get_port()}/") as page:
        assert page.status == 200 and b"<html" in page.read().lower()
    with viser_client(server) as ws:
        seen: dict[str, dict[str, Any]] = {}

        def lights_and_body(message: dict[str, Any]) -> bool:
            if message.get("type") == "EnableLightsMessage":
                seen["lights"] = message
            if message.get("name") == "/odometry/robot/body":
                seen["body"] = message
            return len(seen) == 2
        receive_until(ws, lights_and_body, "the lights' configuration and the robot body")
        assert seen["lights"]["cast_shadow"] is False  # no shadow passes in software WebGL
        body = seen["body"]
        assert body["type"] == "BoxMessage"
        assert tuple(body["props"]["dimensions"]) == pytest.approx(BODY_SIZE)
        scene.update_pose(0.7, 0.1, 0.0)
        moved = receive_until(ws, lambda m: m.get("type") == "SetPositionMessage"
                              and m.get("name") == "/odometry/robot"
                              and m["position"][0] == pytest.approx(0.7), "the robot pose")
        assert tuple(moved["position"]) == pytest.approx((0.7, 0.1, 0.0))


def test_gui_clear_button_and_follow_checkbox_over_the_websocket(
    server: viser.ViserServer, clock: VirtualClock,
) -> None:
    scene = RobotScene(server, show_truth=False, clock=clock)
    drive_line(scene, clock, 0.0, 20)
    scene.flush()
    assert scene.trail.point_count == 20
    with viser_client(server) as ws:
        ws.recv(timeout=WAIT)
        send(ws, "ViewerCameraMessage", wxyz=(1.0, 0.0, 0.0, 0.0), position=(-2.0, -2.0, 2.0),
             fov=1.0, near=0.01, far=100.0, image_height=480, image_width=640,
             look_at=(0.0, 0.0, 0.0), up_direction=(0.0, 0.0, 1.0))
        wait_until(lambda: len(server.get_clients()) == 1, "the client to be registered")
        camera = next(iter(server.get_clients().values())).camera
        wait_until(lambda: camera._state.update_timestamp != 0.0, "the client's camera")
        last = 19 * 0.05  # a new client is centred on the robot at rest at once (issue 26)
        wait_until(lambda: bool(np.allclose(camera.look_at, (last, 0.0, 0.0))), "camera on robot")
        camera.position = (-2.0, -2.0, 2.0)  # the user moves it away, as first reported
        camera.look_at = (0.0, 0.0, 0.0)

        send(ws, "GuiUpdateMessage", uuid=gui_uuid(scene.clear_button), updates={"value": True})
        wait_until(lambda: scene.trail.point_count == 0, "the Clear trail button")
        assert not scene.odometry.trail_view.chunk_handles

        assert scene.follow_robot  # on by default
        send(ws, "GuiUpdateMessage", uuid=gui_uuid(scene.follow_checkbox), updates={"value": False})
        wait_until(lambda: not scene.follow_robot, "Follow robot unticked")
        send(ws, "GuiUpdateMessage", uuid=gui_uuid(scene.follow_checkbox), updates={"value": True})
        wait_until(lambda: scene.follow_robot, "the Follow robot checkbox")
        # ticking the box centres the camera on the robot at rest at once
        wait_until(lambda: bool(np.allclose(camera.look_at, (last, 0.0, 0.0))), "camera on robot")
        np.testing.assert_allclose(camera.position, (last - 2.0, -2.0, 2.0))
        scene.update_pose(3.0, 1.0, 0.0)
        scene.flush()
        np.testing.assert_allclose(camera.look_at, (3.0, 1.0, 0.0))
        np.testing.assert_allclose(camera.position, (1.0, -1.0, 2.0))  # same offset as before


def test_a_new_client_sees_the_parked_robot_its_trail_and_the_camera_on_it_at_once(
    server: viser.ViserServer, clock: VirtualClock,
) -> None:
    """Issue 26 item 4: after a reload the robot at rest was off-screen until it moved."""
    scene = RobotScene(server, show_truth=False, clock=clock)
    drive_line(scene, clock, 0.0, 20)
    scene.update_pose(3.55, -1.65, 0.5)
    scene.flush()  # parked there: nothing more will be sent
    with viser_client(server) as ws:
        seen: dict[str, Any] = {}

        def robot_and_trail(message: dict[str, Any]) -> bool:
            name = str(message.get("name"))
            if message.get("type") == "SetPositionMessage" and name == "/odometry/robot":
                seen["robot"] = tuple(message["position"])
            if "/odometry/trail/chunk_" in name:
                seen["trail"] = True
            return seen.get("robot") == pytest.approx((3.55, -1.65, 0.0)) and "trail" in seen
        receive_until(ws, robot_and_trail, "the parked robot and its trail")
        send(ws, "ViewerCameraMessage", wxyz=(1.0, 0.0, 0.0, 0.0), position=(-1.1, -1.1, 1.0),
             fov=1.0, near=0.01, far=100.0, image_height=480, image_width=640,
             look_at=(0.0, 0.0, 0.0), up_direction=(0.0, 0.0, 1.0))
        looked = receive_until(ws, lambda m: m.get("type") == "SetCameraLookAtMessage",
                               "the camera on the robot")
        assert tuple(looked["look_at"]) == pytest.approx((3.55, -1.65, 0.0))
        camera = next(iter(server.get_clients().values())).camera
        wait_until(lambda: bool(np.allclose(camera.position, (2.45, -2.75, 1.0))),
                   "the camera at the initial offset from the robot")


def test_a_robot_creeping_by_micrometres_sends_no_frame(
    server: viser.ViserServer, clock: VirtualClock,
) -> None:
    """A message keeps viser's client drawing for 250 ms: a robot coasting to rest (the demo's
    true pose creeps) must not send a frame per update."""
    scene = RobotScene(server, show_truth=True, clock=clock)
    assert scene.truth is not None
    scene.update_truth(1.0, 0.0, 0.0)
    frame = scene.truth.frame
    for step in range(1, 20):
        clock.now += 0.25
        scene.update_truth(1.0 + step * 1e-6, 0.0, step * 1e-6)
    np.testing.assert_allclose(frame.position, (1.0, 0.0, 0.0))
    clock.now += 0.25
    scene.update_truth(1.002, 0.0, 0.0)  # two millimetres: drawn
    np.testing.assert_allclose(frame.position, (1.002, 0.0, 0.0))
