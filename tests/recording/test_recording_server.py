"""Recording a real server on the real emulator, read back with `mcap`'s own reader."""

from __future__ import annotations

import errno
import io
import json
import time
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

import pytest

pytest.importorskip("mcap", reason="the record extra is not installed")

from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, make_reader
from starlette.websockets import WebSocketDisconnect

from emulator import Emulator, EmulatorConfig
from emulator.transport import serve_pty
from p3dx_web.core.events import Event, WireFrame
from p3dx_web.recording.service import RecordingStopped
from protocol import FRAME_SIZE, FrameReader, Response, decode
from tests.recording.reading import as_on_the_wire, finished, read, recorded_json, replayed
from tests.web.conftest import controller_of, running_client, server_settings, wait_for

TOKEN = "recording-test-token-0123456789"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
RECORD_SECONDS = 3.0
FOXGLOVE = {"/pose": "foxglove.PoseInFrame", "/tf": "foxglove.FrameTransform",
            "/log": "foxglove.Log"}
P3DX = {"/wire": "p3dx.WireFrame", "/exchange": "p3dx.Exchange", "/odometry": "p3dx.Odometry",
        "/command": "p3dx.Command",
        "/link/counters": "p3dx.LinkCounters", "/config": "p3dx.Config",
        "/truth": "p3dx.GroundTruth", "/odometry/origin": "p3dx.OdometryOrigin"}


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    """One recording of a few seconds of driving over REST; its bytes and listing."""
    directory = tmp_path_factory.mktemp("recordings")
    board = serve_pty(Emulator(EmulatorConfig(watchdog_ms=2000)))
    try:
        settings = server_settings(board, record_dir=directory, token=TOKEN)
        with running_client(settings) as client:
            status = client.post("/api/recording", json={"active": True}, headers=AUTH).json()
            assert status["active"] is True
            assert client.post("/api/mode", json={"mode": "run"}, headers=AUTH).status_code == 200
            controller = controller_of(client)
            rx_before = controller.link.stats.rx_frames
            deadline = time.monotonic() + RECORD_SECONDS
            while time.monotonic() < deadline:
                client.post("/api/velocity", json={"linear": 0.3, "angular": 0.5}, headers=AUTH)
                time.sleep(0.1)
            active = client.get("/api/recording").json()["file"]
            growing = client.get(f"/api/recordings/{active}").content
            status = client.post("/api/recording", json={"active": False}, headers=AUTH).json()
            assert status["active"] is False
            finished(client)
            rx = controller.link.stats.rx_frames - rx_before
            listing = client.get("/api/recordings").json()
            [item] = listing
            response = client.get(f"/api/recordings/{item['name']}")
            assert response.status_code == 200
            missing = [client.get(f"/api/recordings/{name}").status_code
                       for name in ("..%2F..%2Fetc%2Fpasswd", "p3dx-20990101T000000.000Z.mcap",
                                    "..", "%2Fetc%2Fpasswd")]
            yield {"item": item, "data": response.content, "rx": rx, "missing": missing,
                   "growing": growing,
                   "path": directory / item["name"], "poll_hz": settings.poll_hz}
    finally:
        board.close()


def test_listing_and_download(recorded: dict[str, Any]) -> None:
    item = recorded["item"]
    assert item["name"].startswith("p3dx-") and item["name"].endswith(".mcap")
    assert item["size"] == len(recorded["data"]) and item["complete"] is True
    assert RECORD_SECONDS - 0.5 <= item["duration"] <= RECORD_SECONDS + 3.0
    assert abs(item["start"] - time.time()) < 600
    assert recorded["missing"] == [404, 404, 404, 404]


def test_the_file_being_written_downloads_as_far_as_flushed(recorded: dict[str, Any]) -> None:
    growing = recorded["growing"]
    assert 0 < len(growing) < len(recorded["data"])
    assert recorded["data"].startswith(growing)
    topics = [channel.topic for channel, _ in _until_cut(growing)]
    assert topics.count("/odometry") > 10


def _until_cut(data: bytes) -> Iterator[tuple[Any, Any]]:
    try:
        for _s, channel, message in NonSeekingReader(io.BytesIO(data)).iter_messages(
                log_time_order=False):
            yield channel, message
    except McapError:
        return


def test_channels_schemas_and_counts(recorded: dict[str, Any]) -> None:
    summary, by_topic, [metadata] = read(recorded["data"])
    schemas = {c.topic: (summary.schemas[c.schema_id].name, c.message_encoding,
                         summary.schemas[c.schema_id].encoding)
               for c in summary.channels.values()}
    for topic, name in FOXGLOVE.items():
        assert schemas[topic] == (name, "protobuf", "protobuf")
    for topic, name in P3DX.items():
        assert schemas[topic] == (name, "json", "jsonschema")
    odometry = by_topic["/odometry"]
    expected = recorded["poll_hz"] * recorded["item"]["duration"]
    assert 0.3 * expected <= len(odometry) <= 1.5 * expected + 10
    assert len(by_topic["/pose"]) == len(by_topic["/tf"]) == len(odometry)
    assert len(by_topic["/link/counters"]) >= 2
    commands = [json.loads(d) for _, d in by_topic["/command"]]
    assert commands and {c["source"] for c in commands} >= {"rest"}
    assert {json.loads(d)["kind"] for _, d in by_topic["/config"]} == {"robot", "pid", "led"}
    assert metadata.name == "p3dx-web"
    settings = json.loads(metadata.metadata["settings"])
    assert "token" not in settings and TOKEN.encode() not in recorded["data"]
    assert metadata.metadata["serial_url"].startswith("/dev/")
    assert json.loads(metadata.metadata["geometry"])["baseline"] > 0


def test_log_has_the_mode_change(recorded: dict[str, Any]) -> None:
    _summary, by_topic, _ = read(recorded["data"])
    texts = [data for _, data in by_topic["/log"]]
    assert any(b"mode config -> run" in text for text in texts)


def test_raw_frames_decode_to_exactly_the_recorded_odometry(recorded: dict[str, Any]) -> None:
    _summary, by_topic, _ = read(recorded["data"])
    reader = FrameReader()  # CRC checked
    answers: list[Response] = []
    for _, data in by_topic["/wire"]:
        frame = json.loads(data)
        if frame["direction"] == "rx":
            answers += [m for m in reader.feed(bytes.fromhex(frame["data"]))
                        if isinstance(m, Response)]
    assert reader.crc_errors == 0
    odometry = [json.loads(d) for _, d in by_topic["/odometry"]]
    i = 0
    for message in odometry:  # every odometry message is the next matching answer, exactly
        while i < len(answers) and not _same(answers[i], message):
            i += 1
        assert i < len(answers), f"odometry seq {message['seq']} matches no recorded frame"
        i += 1
    assert len(odometry) > 20


def _same(answer: Response, message: dict[str, Any]) -> bool:
    """The first status after link-up carries delta_ms null (its interval counts from reset)."""
    board, ticks = message["firmware"], message["ticks"]  # the board's own, as it sent it
    delta = answer.delta_millis if message["delta_ms"] is None else message["delta_ms"]
    return (answer.position_x, answer.position_y, answer.velocity_linear,
            answer.velocity_angular, answer.ticks_left, answer.ticks_right,
            answer.delta_millis) == (board["x"], board["y"], board["linear"], board["angular"],
                                     ticks["left"], ticks["right"], delta)


class FullDisk(io.FileIO):
    """A real file that fails like a full disk once it holds limit bytes."""

    def __init__(self, path: Path, limit: int) -> None:
        super().__init__(path, "xb")
        self.limit = limit

    def write(self, data: Any) -> int:
        if self.tell() + len(data) > self.limit:
            raise OSError(errno.ENOSPC, "No space left on device")
        return super().write(data)


class Collect:
    """A bus listener keeping the events of some kinds."""

    def __init__(self, *kinds: type) -> None:
        self.accepts = kinds
        self.events: list[Event] = []

    def on_event(self, event: Event) -> None:
        self.events.append(event)

    def stop(self) -> None:
        pass


def test_disk_full_stops_the_recording_and_not_the_link(tmp_path: Path) -> None:
    board = serve_pty(Emulator(EmulatorConfig(watchdog_ms=2000)))
    try:
        with running_client(server_settings(board, record_dir=tmp_path)) as client:
            controller = controller_of(client)
            service = client.app.state.recording  # type: ignore[attr-defined]

            def small_disk(path: Path) -> IO[bytes]:
                return io.BufferedWriter(FullDisk(path, 40_000))

            service.opener = small_disk
            stopped = Collect(RecordingStopped)
            controller.bus.add_listener(stopped)
            client.post("/api/mode", json={"mode": "run"})
            reconnects, stalls = controller.link.stats.reconnects, controller.link.stats.stalls
            assert client.post("/api/recording", json={"active": True}).json()["active"]
            wait_for(lambda: stopped.events, timeout=60, what="the recording to stop")
            status = client.get("/api/recording").json()
            assert status["active"] is False and "No space left" in status["error"]
            [event] = stopped.events
            assert isinstance(event, RecordingStopped) and "No space left" in event.reason
            rx = controller.link.stats.rx_frames
            wait_for(lambda: controller.link.stats.rx_frames >= rx + 25, timeout=20,
                     what="the link to go on exchanging after the failure")
            assert controller.link.connected and controller.mode.value == "run"
            assert (controller.link.stats.reconnects, controller.link.stats.stalls) == (
                reconnects, stalls)
            assert not controller.bus.wants(WireFrame)  # the recorder left the bus
            [path] = tmp_path.iterdir()
            assert 0 < path.stat().st_size <= 40_000
    finally:
        board.close()


def test_replay_reproduces_the_recorded_odometry(recorded: dict[str, Any]) -> None:
    with replayed(recorded["path"]) as (client, seen):
        status = client.get("/api/replay").json()
        assert status["recorded"] is not None and status["position"] > 0
        assert client.get("/api/state").json()["mode"] == "run"  # inferred from the frames
        refused = [client.post("/api/mode", json={"mode": "run"}),
                   client.post("/api/velocity", json={"linear": 0.1, "angular": 0.0}),
                   client.put("/api/config/robot", json={}),
                   client.post("/api/recording", json={"active": True}),
                   client.post("/api/odometry/reset", json={})]
        assert [r.status_code for r in refused] == [409] * 5
        assert all(r.json()["result"] == "replaying" for r in refused[:3])
        with pytest.raises(WebSocketDisconnect), client.websocket_connect("/ws/teleop"):
            pass
    recorded_odometry = recorded_json(recorded["data"], "/odometry")
    assert len(seen.messages) == len(recorded_odometry) > 20
    # Every message, the host estimate included (pose, twist, covariances, gaps, seq, stamp,
    # the command's source), is the recorded one to the last bit.
    assert [as_on_the_wire(m) for m in seen.messages] == [
        as_on_the_wire(m) for m in recorded_odometry]


def test_batch_columns_match_the_decoder(recorded: dict[str, Any]) -> None:
    from p3dx_web.recording.batch import wire_columns

    stamps, frames = wire_columns(recorded["path"])
    _summary, by_topic, _ = read(recorded["data"])
    rx = [json.loads(d) for _, d in by_topic["/wire"]]
    whole = [bytes.fromhex(f["data"]) for f in rx if f["direction"] == "rx" and f["ok"]]
    decoded = [decode(frame) for frame in whole if len(frame) == FRAME_SIZE]  # CRC checked
    assert len(frames) == len(stamps) == len(decoded) > 20
    assert [int(t) for t in frames["ticks_left"]] == [m.ticks_left for m in decoded]
    assert [float(x) for x in frames["position_x"]] == [m.position_x for m in decoded]


def test_foxglove_channels_decode_to_the_odometry_pose(recorded: dict[str, Any]) -> None:
    """/pose and /tf through a generic protobuf decoder built from the file's own schemas."""
    from mcap_protobuf.decoder import DecoderFactory

    reader = make_reader(io.BytesIO(recorded["data"]), decoder_factories=[DecoderFactory()])
    decoded: dict[str, list[Any]] = {"/pose": [], "/tf": [], "/log": []}
    for _s, channel, _m, message in reader.iter_decoded_messages(
            topics=list(decoded), log_time_order=False):
        decoded[channel.topic].append(message)
    _summary, by_topic, _ = read(recorded["data"])
    odometry = [json.loads(d) for _, d in by_topic["/odometry"]]
    assert len(decoded["/pose"]) == len(decoded["/tf"]) == len(odometry)
    for pose, tf, message in zip(decoded["/pose"], decoded["/tf"], odometry, strict=True):
        expected = message["pose"]
        assert (pose.frame_id, tf.parent_frame_id, tf.child_frame_id) == (
            "odom", "odom", "base_link")
        assert (pose.pose.position.x, pose.pose.position.y) == (expected["x"], expected["y"])
        assert (tf.translation.x, tf.rotation.z, tf.rotation.w) == (
            expected["x"], expected["orientation"]["z"], expected["orientation"]["w"])
        assert abs(pose.timestamp.seconds + pose.timestamp.nanos / 1e9 - message["stamp"]) < 1e-6
    assert any("mode config -> run" in log.message for log in decoded["/log"])
