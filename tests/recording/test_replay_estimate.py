"""A replay continues the host estimate exactly from a recording started mid-drive, across an
odometry reset and an e-stop, and a seek shows the estimate a play from the start shows.
(The state a recorded origin holds is checked to continue bit for bit, lost answers and a
link-up pending, in tests/web/test_host_odometry_state.py.)"""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("mcap", reason="the record extra is not installed")

from emulator import Emulator, EmulatorConfig
from emulator.transport import serve_pty
from tests.recording.reading import as_on_the_wire, finished, recorded_json, replayed
from tests.web.conftest import controller_of, running_client, server_settings, wait_for

RESET = {"x": 1.0, "y": -0.5, "theta": 2.0}


def drive(client: Any, seconds: float) -> None:
    """Hold a turning command over REST for seconds."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        client.post("/api/velocity", json={"linear": 0.3, "angular": 0.6})
        time.sleep(0.1)


@pytest.fixture(scope="module")
def mid_drive(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    """A recording begun while driving; a reset, an e-stop and its release inside it."""
    directory = tmp_path_factory.mktemp("mid-drive")
    board = serve_pty(Emulator(EmulatorConfig(watchdog_ms=2000)))
    try:
        with running_client(server_settings(board, record_dir=directory)) as client:
            controller = controller_of(client)
            assert client.post("/api/mode", json={"mode": "run"}).status_code == 200
            drive(client, 1.0)  # the estimate is well away from its origin before the file
            assert client.post("/api/recording", json={"active": True}).json()["active"]
            drive(client, 1.0)
            assert client.post("/api/odometry/reset", json=RESET).status_code == 200
            drive(client, 0.8)
            assert client.post("/api/emergency", json={"active": True}).status_code == 200
            time.sleep(0.3)
            assert client.post("/api/emergency", json={"active": False}).status_code == 200
            wait_for(lambda: controller.mode.value == "run", timeout=10, what="back in Run")
            drive(client, 0.8)
            client.post("/api/recording", json={"active": False})
            finished(client)
            [path] = directory.iterdir()
            yield {"path": path, "data": path.read_bytes()}
    finally:
        board.close()


def after_first_origin(data: bytes) -> tuple[float, list[dict[str, Any]]]:
    """The first origin's key (the last exchange it took in, or its own stamp) and the
    recorded odometry after it."""
    [first, *_] = recorded_json(data, "/odometry/origin")
    key = first["state"]["after"]
    assert key is not None  # the file began mid-drive: the estimate had taken answers in
    return key, [m for m in recorded_json(data, "/odometry") if m["stamp"] > key]


def test_the_file_holds_an_origin_at_its_start_and_after_the_reset(
        mid_drive: dict[str, Any]) -> None:
    origins = recorded_json(mid_drive["data"], "/odometry/origin")
    assert [o["reason"] for o in origins] == ["file_start", "reset"]
    start = origins[0]["state"]["reckoner"]
    assert abs(start["x"]) + abs(start["y"]) > 0.05  # it did not start from the origin
    assert origins[1]["state"]["resets"] == 1


def test_replay_continues_the_estimate_exactly(mid_drive: dict[str, Any]) -> None:
    key, expected = after_first_origin(mid_drive["data"])
    with replayed(mid_drive["path"]) as (_client, seen):
        pass
    again = [m for m in seen.messages if m["stamp"] > key]
    assert len(again) == len(expected) > 50
    assert [as_on_the_wire(m) for m in again] == [as_on_the_wire(m) for m in expected]
    reset = [m for m in again if m["resets"] == 1]
    assert reset and abs(reset[0]["pose"]["x"] - RESET["x"]) < 0.05
    assert {m["command"]["source"] for m in again} >= {"rest"}


def test_a_seek_shows_what_a_play_from_the_start_shows(mid_drive: dict[str, Any]) -> None:
    _key, expected = after_first_origin(mid_drive["data"])
    by_stamp = {m["stamp"]: m for m in expected}
    with replayed(mid_drive["path"]) as (client, seen):
        controller = controller_of(client)
        duration = client.get("/api/replay").json()["duration"]
        for fraction in (0.7, 0.3):  # forward of the start, then back
            seen.messages.clear()
            status = client.post("/api/replay", json={"position": fraction * duration,
                                                      "playing": False}).json()
            wait_for(lambda: seen.messages and not controller.bus.muted, timeout=30,
                     what="the seek to be played up to")
            [shown] = seen.messages  # one message: the silent replay up to it is not heard
            # the last odometry before the playhead, as the live server sent it
            assert shown == controller.latest_odometry and shown["stamp"] in by_stamp
            assert as_on_the_wire(shown) == as_on_the_wire(by_stamp[shown["stamp"]])
            assert shown["stamp"] == status["recorded"]["stamp"]


def rewritten(source: Path, target: Path, topic: str, change: Any) -> Path:
    """A copy of source with every message on topic passed through change(dict) -> dict,
    written with `mcap`'s own writer (channels and schemas as they were)."""
    import json

    from mcap.reader import make_reader
    from mcap.writer import Writer

    with source.open("rb") as stream, target.open("wb") as out:
        reader = make_reader(stream)
        writer = Writer(out)
        writer.start()
        schemas: dict[int, int] = {}
        channels: dict[int, int] = {}
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            if channel.id not in channels:
                if schema is not None and schema.id not in schemas:
                    schemas[schema.id] = writer.register_schema(schema.name, schema.encoding,
                                                                schema.data)
                channels[channel.id] = writer.register_channel(
                    channel.topic, channel.message_encoding,
                    schemas[schema.id] if schema is not None else 0)
            data = message.data
            if channel.topic == topic:
                data = json.dumps(change(json.loads(data))).encode()
            writer.add_message(channels[channel.id], message.log_time, data, message.publish_time)
        writer.finish()
    return target


@pytest.mark.parametrize("name, change", [
    ("a mode that is none", lambda o: {**o, "mode": "bogus"}),
    ("a state without its reckoner", lambda o: {**o, "state": {"after": None}}),
    ("an endless seq", lambda o: {**o, "seq": float("inf")}),
])
def test_an_origin_that_cannot_be_restored_is_skipped_and_the_replay_plays(
        mid_drive: dict[str, Any], tmp_path: Path, name: str, change: Any) -> None:
    path = rewritten(mid_drive["path"], tmp_path / "odd.mcap", "/odometry/origin", change)
    with replayed(path) as (client, seen):
        assert client.app.state.replay._thread.is_alive()  # type: ignore[attr-defined]
    assert len(seen.messages) > 50


def test_a_stamp_that_is_no_number_is_refused(mid_drive: dict[str, Any], tmp_path: Path) -> None:
    from p3dx_web.recording.replay import ReplayError, check

    path = rewritten(mid_drive["path"], tmp_path / "nan.mcap", "/exchange",
                     lambda e: {**e, "stamp": float("nan")})
    with pytest.raises(ReplayError, match="stamp is nan"):
        check(path)
