"""The recorder's writer and thread on their own: files read back with mcap's own readers."""

from __future__ import annotations

import errno
import io
import json
import time
from pathlib import Path
from typing import IO

import pytest

pytest.importorskip("mcap", reason="the record extra is not installed")

from mcap.reader import make_reader

from p3dx_web.core.events import CommandSent, ModeChanged, Odometry, WireFrame
from p3dx_web.recording import files
from p3dx_web.recording.recorder import Recorder
from p3dx_web.recording.writer import RotatingWriter
from protocol import RunGetStatus, encode
from tests.waiting import wait_for

POSE = {"x": 1.0, "y": 2.0, "theta": 0.5,
        "orientation": {"x": 0.0, "y": 0.0, "z": 0.2474, "w": 0.9689}}


def writer_in(directory: Path, **overrides: object) -> RotatingWriter:
    """A writer with generous limits unless overridden."""
    options: dict = {"metadata": {"version": "test"}, "max_bytes": 1 << 30,
                     "max_seconds": 3600.0, "quota": 1 << 32}
    options.update(overrides)
    return RotatingWriter(directory, **options)  # type: ignore[arg-type]


def feed(recorder: Recorder, start: float, count: int) -> None:
    """count exchanges' worth of events, 20 ms apart in log time."""
    frame = encode(RunGetStatus())
    for i in range(count):
        stamp = start + i * 0.02
        recorder.on_event(WireFrame(stamp, "tx", frame, True))
        recorder.on_event(Odometry(stamp, {"stamp": stamp, "seq": i, "pose": POSE}))
        if i % 10 == 0:
            recorder.on_event(CommandSent(stamp, 0.1, 0.0, "teleop"))
    recorder.on_event(ModeChanged(start, "run", "config"))


def test_channels_schemas_and_counts(tmp_path: Path) -> None:
    recorder = Recorder(writer_in(tmp_path), counters=lambda: {"tx_frames": 1})
    recorder.start()
    feed(recorder, time.time(), 100)
    recorder.stop()
    assert recorder.join(10)
    [path] = files.recordings(tmp_path)
    with path.open("rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        assert summary is not None
        schemas = {c.topic: (c.message_encoding, summary.schemas[c.schema_id].name,
                             summary.schemas[c.schema_id].encoding)
                   for c in summary.channels.values()}
        counts = {summary.channels[cid].topic: n
                  for cid, n in summary.statistics.channel_message_counts.items()}
        [metadata] = list(reader.iter_metadata())
    assert schemas["/pose"] == ("protobuf", "foxglove.PoseInFrame", "protobuf")
    assert schemas["/tf"] == ("protobuf", "foxglove.FrameTransform", "protobuf")
    assert schemas["/log"] == ("protobuf", "foxglove.Log", "protobuf")
    assert schemas["/wire"] == ("json", "p3dx.WireFrame", "jsonschema")
    assert schemas["/odometry"] == ("json", "p3dx.Odometry", "jsonschema")
    assert counts["/wire"] == counts["/odometry"] == counts["/pose"] == counts["/tf"] == 100
    assert counts["/command"] == 10 and counts["/log"] == 1 and counts["/link/counters"] >= 1
    assert metadata.name == "p3dx-web" and metadata.metadata["version"] == "test"
    info = files.describe(path)
    assert info.complete and info.duration == pytest.approx(99 * 0.02, abs=0.01)


def test_rotation_and_quota(tmp_path: Path) -> None:
    writer = writer_in(tmp_path, max_bytes=20_000, quota=60_000, chunk_size=4096)
    recorder = Recorder(writer)
    recorder.start()
    feed(recorder, time.time(), 2000)
    recorder.stop()
    assert recorder.join(20)
    left = files.recordings(tmp_path)
    assert len(writer.files) > len(left) >= 2 and writer.deleted
    # the quota counts finished files; the newest, never deleted, may pass max_bytes by the
    # chunk open when it rotated, plus its summary (allowed one more chunk's worth)
    assert sum(p.stat().st_size for p in left) <= 60_000 + 20_000 + 2 * 4096
    assert [p.name for p in left] == writer.files[-len(left):]  # the oldest went first
    for path in left:
        with path.open("rb") as stream:
            assert make_reader(stream).get_summary() is not None


class FullDisk(io.BytesIO):
    """A file that fails like a full disk once it holds limit bytes."""

    def __init__(self, limit: int) -> None:
        super().__init__()
        self.limit = limit

    def write(self, data: object) -> int:  # type: ignore[override]
        if self.tell() + len(data) > self.limit:  # type: ignore[arg-type]
            raise OSError(errno.ENOSPC, "No space left on device")
        return super().write(data)  # type: ignore[arg-type]


def test_disk_full_stops_the_recording_with_a_reason(tmp_path: Path) -> None:
    def opener(path: Path) -> IO[bytes]:
        return FullDisk(30_000)

    reasons: list[str | None] = []
    recorder = Recorder(writer_in(tmp_path, opener=opener, chunk_size=2048),
                        on_stopped=reasons.append)
    recorder.start()
    feed(recorder, time.time(), 3000)
    wait_for(lambda: reasons, what="the recorder to stop")
    assert reasons[0] is not None and "No space left" in reasons[0]
    assert not recorder.running and recorder.error == reasons[0]
    recorder.on_event(WireFrame(0.0, "tx", b"x", True))  # after the failure: ignored, no raise


def test_names_and_lookup(tmp_path: Path) -> None:
    name = files.file_name(1797450000.25, tmp_path)
    assert name == "p3dx-20261216T194000.250Z.mcap"
    assert files.start_of(name) == pytest.approx(1797450000.25)
    (tmp_path / name).write_bytes(b"")
    assert files.file_name(1797450000.25, tmp_path) == "p3dx-20261216T194000.250Z-1.mcap"
    assert files.find(tmp_path, name) == tmp_path / name
    for bad in ("../x.mcap", "p3dx-20261216T194000.250Z.mcap/../../etc", "..", "a/b"):
        assert files.find(tmp_path, bad) is None
    outside = tmp_path.parent / "p3dx-20261216T194001.000Z.mcap"
    outside.write_bytes(b"")
    (tmp_path / outside.name).symlink_to(outside)
    assert files.find(tmp_path, outside.name) is None
    outside.unlink()


def test_killed_file_reads_up_to_the_last_flush(tmp_path: Path) -> None:
    """A file never finished (the process died) still yields every flushed message."""
    writer = writer_in(tmp_path, chunk_size=8192)
    start = time.time()
    for i in range(500):
        writer.write(("/wire", start + i * 0.02, json.dumps({"i": i}).encode()))
    writer.flush()
    for i in range(500, 520):
        writer.write(("/wire", start + i * 0.02, json.dumps({"i": i}).encode()))
    assert writer._stream is not None
    writer._stream.flush()  # what the OS holds when the process is killed now
    path = writer.path
    assert path is not None
    with path.open("rb") as stream:
        seen = [json.loads(data)["i"] for _t, _ns, data in files.read_until_cut(stream)]
    assert seen[:500] == list(range(500))



def test_rotation_by_duration_starts_each_file_with_the_preamble(tmp_path: Path) -> None:
    def preamble(stamp: float) -> list[tuple[str, float, bytes]]:
        return [("/config", stamp, b'{"kind":"robot","values":{}}')]

    writer = writer_in(tmp_path, max_seconds=10.0, preamble=preamble)
    start = 1797450000.0
    for i in range(250):  # 25 s of log time at 10 Hz
        writer.write(("/wire", start + i * 0.1, b'{"direction":"rx","ok":true,"data":""}'))
    writer.finish()
    paths = files.recordings(tmp_path)
    assert len(paths) == 3
    for path in paths:
        with path.open("rb") as stream:
            reader = make_reader(stream)
            summary = reader.get_summary()
            assert summary is not None and summary.statistics is not None
            span = summary.statistics.message_end_time - summary.statistics.message_start_time
            assert span < 10e9
            first = next(reader.iter_messages(log_time_order=True))
            assert first[1].topic == "/config"


@pytest.mark.parametrize("topics", [set(), {"/odometry"}, {"/pose"}, {"/tf", "/log"},
                                    {"/odometry", "/pose", "/tf"}])
def test_only_the_wanted_topics_are_built(topics: set[str]) -> None:
    from p3dx_web.recording.channels import records_of

    event = Odometry(time.time(), {"stamp": 1.0, "pose": POSE})
    everything = {topic: data for topic, _, data in records_of(event)}
    assert set(everything) == {"/odometry", "/pose", "/tf"}
    some = list(records_of(event, topics.__contains__))
    assert {topic: data for topic, _, data in some} == {
        topic: data for topic, data in everything.items() if topic in topics}
    mode = ModeChanged(time.time(), "run", "config")
    assert [r[0] for r in records_of(mode, topics.__contains__)] == (
        ["/log"] if "/log" in topics else [])
