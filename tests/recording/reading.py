"""What the recording tests share: reading a file back with `mcap`'s own reader, waiting for
a recording to be finished, and a replaying server played once from its start."""

from __future__ import annotations

import io
import json
import struct
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from fastapi.testclient import TestClient
from mcap.reader import make_reader

from tests.waiting import OdometryCollector, wait_for


def read(data: bytes) -> tuple[Any, dict[str, list[tuple[int, bytes]]], list[Any]]:
    """(summary, messages by topic, metadata records) with mcap's seeking reader."""
    reader = make_reader(io.BytesIO(data))
    by_topic: dict[str, list[tuple[int, bytes]]] = {}
    for _schema, channel, message in reader.iter_messages(log_time_order=False):
        by_topic.setdefault(channel.topic, []).append((message.log_time, message.data))
    return reader.get_summary(), by_topic, list(reader.iter_metadata())


def recorded_json(data: bytes, topic: str) -> list[dict[str, Any]]:
    """Every message of a JSON topic, decoded, in file order."""
    _summary, by_topic, _ = read(data)
    return [json.loads(d) for _, d in by_topic.get(topic, [])]


def finished(client: TestClient) -> None:
    """Wait until every stopped recorder has written its summary."""
    service = client.app.state.recording  # type: ignore[attr-defined]
    for recorder in service._finishing:
        assert recorder.join(20)


def as_on_the_wire(message: dict[str, Any]) -> dict[str, Any]:
    """message with its command as the float32 the wire holds (live, the message has the
    arbiter's float64 before encoding; a replay knows only the frame)."""
    command = message["command"]
    return {**message, "command": {**command, "linear": _f32(command["linear"]),
                                   "angular": _f32(command["angular"])}}


def _f32(value: float) -> float:
    return float(struct.unpack("<f", struct.pack("<f", value))[0])


@contextmanager
def replayed(path: Path, speed: float = 20.0) -> Iterator[tuple[TestClient, OdometryCollector]]:
    """A server replaying path, played once from the start to the end; the odometry it sent
    on that play (the client stays open for more)."""
    from p3dx_web.app import create_app
    from p3dx_web.core.settings import Settings

    settings = Settings(replay=path, replay_speed=speed, viser=False)
    with TestClient(create_app(settings), base_url="http://127.0.0.1:8000") as client:
        controller = client.app.state.controller  # type: ignore[attr-defined]
        seen = OdometryCollector()
        controller.bus.add_listener(seen)
        assert client.post("/api/replay", json={"playing": False}).status_code == 200
        wait_for(lambda: controller.bus.muted is False, what="any seek to be done")
        seen.messages.clear()
        total = client.post("/api/replay", json={"position": 0, "playing": True}).json()[
            "exchanges"]
        wait_for(lambda: client.get("/api/replay").json()["played"] == total, timeout=60,
                 what="the replay to reach the end")
        yield client, seen
