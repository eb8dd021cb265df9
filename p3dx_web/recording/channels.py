"""What a recording holds: one MCAP channel per topic, and how each event becomes messages.

Foxglove's own schemas (`foxglove.PoseInFrame`, `foxglove.FrameTransform`, `foxglove.Log`) are
protobuf, built by `foxglove-sdk`, so Foxglove's 3D, Plot and Log panels need no set-up. The
p3dx channels are JSON with a JSON Schema (`jsonschema`) under the names in `JSON_SCHEMAS`.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

from foxglove import messages as fox

from p3dx_web.core.events import (
    CommandSent,
    ConfigAccepted,
    EstopChanged,
    Exchange,
    LinkNotice,
    LinkStatus,
    ModeChanged,
    Odometry,
    OdometryOrigin,
    WireFrame,
)
from protocol import result_name

WIRE, ODOMETRY, POSE, TF, COMMAND, LOG = "/wire", "/odometry", "/pose", "/tf", "/command", "/log"
COUNTERS, CONFIG, TRUTH, EXCHANGE = "/link/counters", "/config", "/truth", "/exchange"
ORIGIN = "/odometry/origin"
LOG_NAME = "p3dx-web"

_NUMBER = {"type": "number"}
JSON_SCHEMAS: dict[str, tuple[str, dict[str, Any]]] = {
    WIRE: ("p3dx.WireFrame", {
        "type": "object",
        "description": "One 41-byte frame as sent (tx) or received (rx); ok is false for a "
                       "damaged one (bad CRC, unknown type). data is the frame in hex.",
        "properties": {"direction": {"type": "string", "enum": ["tx", "rx"]},
                       "ok": {"type": "boolean"},
                       "data": {"type": "string", "contentEncoding": "base16"}},
        "required": ["direction", "ok", "data"]}),
    EXCHANGE: ("p3dx.Exchange", {
        "type": "object",
        "description": "The link's verdict on one request: answered in time or not, and the "
                       "answer's result. The bytes are on /wire; this says which rx frame was "
                       "the answer (a late one is drained and dropped), so a replay pairs them "
                       "as the link did.",
        "properties": {"request": {"type": "string"}, "answered": {"type": "boolean"},
                       "result": {"type": ["string", "null"]},
                       "stamp": {"type": "number", "description": "the link's stamp (s), "
                                 "exactly (log_time holds it to the nanosecond)"}},
        "required": ["request", "answered", "result"]}),
    ORIGIN: ("p3dx.OdometryOrigin", {
        "type": "object",
        "description": "The host estimate's whole state, so a replay continues from it "
                       "exactly: at the start of every file, after an odometry reset, after "
                       "the link lost sight of the board (down, stalled, Config) and after "
                       "a power cycle. state.after is the stamp of the last exchange it took "
                       "in; mode the firmware mode; first_status whether the next status "
                       "answer is the first since link-up; seq the last odometry message's.",
        "properties": {"reason": {"type": "string"}, "mode": {"type": "string"},
                       "first_status": {"type": "boolean"}, "seq": {"type": "integer"},
                       "state": {"type": "object"}},
        "required": ["reason", "mode", "first_status", "seq", "state"]}),
    ODOMETRY: ("p3dx.Odometry", {
        "type": "object",
        "description": "The API's odometry message exactly as /ws/odometry sends it.",
        "properties": {"stamp": _NUMBER, "seq": {"type": "integer"},
                       "pose": {"type": "object"}, "twist": {"type": "object"}},
        "additionalProperties": True}),
    COMMAND: ("p3dx.Command", {
        "type": "object",
        "description": "A Run_SetVelocity that went out: m/s, rad/s, and whose command it was.",
        "properties": {"linear": _NUMBER, "angular": _NUMBER,
                       "source": {"type": ["string", "null"]}},
        "required": ["linear", "angular", "source"]}),
    COUNTERS: ("p3dx.LinkCounters", {
        "type": "object",
        "description": "The link's counters since start-up, once a second.",
        "additionalProperties": {"type": ["number", "boolean", "null"]}}),
    CONFIG: ("p3dx.Config", {
        "type": "object",
        "description": "A configuration the firmware accepted (robot, pid or led), SI units.",
        "properties": {"kind": {"type": "string", "enum": ["robot", "pid", "led"]},
                       "values": {"type": "object"}},
        "required": ["kind", "values"]}),
    TRUTH: ("p3dx.GroundTruth", {
        "type": "object",
        "description": "Demo only: the emulated robot's true pose (m, rad), a few times a second.",
        "properties": {"x": _NUMBER, "y": _NUMBER, "theta": _NUMBER},
        "required": ["x", "y", "theta"]}),
}
FOXGLOVE_TOPICS: dict[str, Any] = {POSE: fox.PoseInFrame, TF: fox.FrameTransform, LOG: fox.Log}


@dataclass(frozen=True)
class ChannelSpec:
    """One MCAP channel: topic, message encoding, schema name, schema encoding and text."""

    topic: str
    message_encoding: str
    schema_name: str
    schema_encoding: str
    schema_data: bytes


def channel_specs() -> list[ChannelSpec]:
    """Every channel a recording declares, JSON ones first."""
    specs = [ChannelSpec(topic, "json", name, "jsonschema", json.dumps(schema).encode())
             for topic, (name, schema) in JSON_SCHEMAS.items()]
    for topic, kind in FOXGLOVE_TOPICS.items():
        schema = kind.get_schema()
        specs.append(ChannelSpec(topic, "protobuf", schema.name, schema.encoding, schema.data))
    return specs


Record = tuple[str, float, bytes]
"""(topic, wall-clock stamp in s, encoded message)."""


def json_bytes(value: Any) -> bytes:
    """value as compact JSON."""
    return json.dumps(value, separators=(",", ":")).encode()


def _stamp(stamp: float) -> fox.Timestamp:
    return fox.Timestamp.from_epoch_secs(stamp)


Wanted = Callable[[str], bool]
"""Whether a topic's messages are wanted (a converter skips building the others)."""


def _everything(_topic: str) -> bool:
    return True


def pose_records(stamp: float, pose: dict[str, Any],
                 wanted: Wanted = _everything) -> Iterator[Record]:
    """odom→base_link as foxglove.PoseInFrame and foxglove.FrameTransform."""
    want_pose, want_tf = wanted(POSE), wanted(TF)
    if not (want_pose or want_tf):
        return
    q = pose.get("orientation") or {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
    position = fox.Vector3(x=float(pose["x"]), y=float(pose["y"]), z=0.0)
    rotation = fox.Quaternion(x=q["x"], y=q["y"], z=q["z"], w=q["w"])
    ts = _stamp(stamp)
    if want_pose:
        yield POSE, stamp, fox.PoseInFrame(
            timestamp=ts, frame_id="odom",
            pose=fox.Pose(position=position, orientation=rotation)).encode()
    if want_tf:
        yield TF, stamp, fox.FrameTransform(
            timestamp=ts, parent_frame_id="odom", child_frame_id="base_link",
            translation=position, rotation=rotation).encode()


def log_record(stamp: float, level: Any, text: str) -> Record:
    """A foxglove.Log line on /log."""
    return LOG, stamp, fox.Log(timestamp=_stamp(stamp), level=level, message=text,
                               name=LOG_NAME).encode()


def _wire(e: WireFrame) -> Iterator[Record]:
    yield WIRE, e.stamp, json_bytes({"direction": e.direction, "ok": e.ok, "data": e.data.hex()})


def _exchange(e: Exchange) -> Iterator[Record]:
    answer = e.answer
    yield EXCHANGE, e.stamp, json_bytes({
        "request": e.request.type.name, "answered": answer is not None,
        "result": result_name(int(answer.result)) if answer is not None else None,
        "stamp": e.stamp})


def origin_record(e: OdometryOrigin) -> Record:
    """The host estimate's state on /odometry/origin."""
    return ORIGIN, e.stamp, json_bytes({"reason": e.reason, "mode": e.mode,
                                        "first_status": e.first_status, "seq": e.seq,
                                        "state": e.state})


def _origin(e: OdometryOrigin) -> Iterator[Record]:
    yield origin_record(e)


def _odometry(e: Odometry, wanted: Wanted = _everything) -> Iterator[Record]:
    if wanted(ODOMETRY):
        yield ODOMETRY, e.stamp, e.encoded.encode()
    pose = e.message.get("pose")
    if isinstance(pose, dict) and "x" in pose:
        yield from pose_records(e.stamp, pose, wanted)


def _command(e: CommandSent) -> Iterator[Record]:
    command = {"linear": e.linear, "angular": e.angular, "source": e.source}
    yield COMMAND, e.stamp, json_bytes(command)


def _config(e: ConfigAccepted) -> Iterator[Record]:
    yield CONFIG, e.stamp, json_bytes({"kind": e.kind, "values": e.values})


def _mode(e: ModeChanged) -> Iterator[Record]:
    yield log_record(e.stamp, fox.LogLevel.Info, f"mode {e.previous} -> {e.mode}")


def _estop(e: EstopChanged) -> Iterator[Record]:
    if e.latched:
        yield log_record(e.stamp, fox.LogLevel.Warning, f"e-stop latched by {e.source}")
    else:
        yield log_record(e.stamp, fox.LogLevel.Info, "e-stop released")


def _notice(e: LinkNotice) -> Iterator[Record]:
    fields = " ".join(f"{k}={v}" for k, v in e.event.items() if k != "stamp")
    yield log_record(e.stamp, fox.LogLevel.Error, f"unsolicited frame: {fields}")


def _link(e: LinkStatus) -> Iterator[Record]:
    if e.connected:
        yield log_record(e.stamp, fox.LogLevel.Info, f"link up on {e.url}")
    else:
        why = f": {e.reason}" if e.reason else ""
        yield log_record(e.stamp, fox.LogLevel.Warning, f"link down on {e.url}{why}")


CONVERTERS: dict[type, Callable[[Any], Iterator[Record]]] = {
    WireFrame: _wire, Exchange: _exchange, Odometry: _odometry, CommandSent: _command,
    ConfigAccepted: _config, OdometryOrigin: _origin,
    ModeChanged: _mode, EstopChanged: _estop, LinkNotice: _notice, LinkStatus: _link,
}
RECORDED_EVENTS: tuple[type, ...] = tuple(CONVERTERS)


def records_of(event: object, wanted: Wanted | None = None) -> Iterator[Record]:
    """The messages one bus event becomes (none for an event kind not recorded); with
    wanted, only those of the topics it wants, and only those are built."""
    if type(event) is Odometry:  # the costly one: JSON, and two protobuf encodings
        return _odometry(event, wanted or _everything)
    convert = CONVERTERS.get(type(event))
    if convert is None:
        return iter(())
    records = convert(event)
    return records if wanted is None else (r for r in records if wanted(r[0]))


def counters_record(stamp: float, counters: dict[str, Any]) -> Record:
    """The link counters message."""
    return COUNTERS, stamp, json_bytes(counters)


def truth_record(stamp: float, x: float, y: float, theta: float) -> Record:
    """The demo's ground truth message."""
    return TRUTH, stamp, json_bytes({"x": x, "y": y, "theta": theta})
