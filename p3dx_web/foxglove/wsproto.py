"""The Foxglove WebSocket protocol v1 (subprotocol `foxglove.websocket.v1`), sans I/O.

Text messages are JSON objects with an `op`; binary messages start with a one-byte opcode,
integers little-endian. Server → client: serverInfo, status, removeStatus, advertise,
parameterValues, advertiseServices, serviceCallFailure (JSON); Message Data 0x01, Service
Call Response 0x03 (binary). Client → server: subscribe, unsubscribe, advertise, unadvertise,
getParameters, setParameters (JSON); Client Message Data 0x01, Service Call Request 0x02.
"""

from __future__ import annotations

import base64
import json
import struct
from dataclasses import dataclass
from typing import Any

SUBPROTOCOL = "foxglove.websocket.v1"
MESSAGE_DATA = 0x01
SERVICE_CALL_RESPONSE = 0x03
CLIENT_MESSAGE_DATA = 0x01
SERVICE_CALL_REQUEST = 0x02
_MESSAGE_HEADER = struct.Struct("<BIQ")
_CLIENT_HEADER = struct.Struct("<BI")
_SERVICE_HEADER = struct.Struct("<BIII")
INFO, WARNING, ERROR = 0, 1, 2


class ProtocolViolation(ValueError):
    """A client message that does not follow the protocol (answered with an error status)."""


@dataclass(frozen=True, slots=True)
class ClientData:
    """Client Message Data: a payload on a channel the client advertised."""

    channel_id: int
    payload: bytes


@dataclass(frozen=True, slots=True)
class ServiceCall:
    """Service Call Request: call_id chosen by the client, payload in encoding."""

    service_id: int
    call_id: int
    encoding: str
    payload: bytes


def text(op: str, **fields: Any) -> str:
    """One JSON message."""
    return json.dumps({"op": op, **fields}, separators=(",", ":"))


def server_info(name: str, capabilities: list[str], encodings: list[str],
                metadata: dict[str, str], session_id: str) -> str:
    """The first message to every client."""
    info: dict[str, Any] = {"name": name, "capabilities": capabilities,
                            "metadata": metadata, "sessionId": session_id}
    if encodings:
        info["supportedEncodings"] = encodings
    return text("serverInfo", **info)


def status(level: int, message: str, status_id: str | None = None) -> str:
    """A status line the client shows to the user (0 info, 1 warning, 2 error)."""
    fields: dict[str, Any] = {"level": level, "message": message}
    if status_id is not None:
        fields["id"] = status_id
    return text("status", **fields)


def remove_status(status_ids: list[str]) -> str:
    """Withdraw status lines sent with these ids."""
    return text("removeStatus", statusIds=status_ids)


def schema_text(schema_encoding: str, data: bytes) -> str:
    """A schema as the advertise message carries it: base64 for binary schemas."""
    if schema_encoding in ("protobuf", "flatbuffer"):
        return base64.b64encode(data).decode("ascii")
    return data.decode("utf-8")


def message_data(subscription_id: int, log_time_ns: int, payload: bytes) -> bytes:
    """Message Data (0x01) for one subscription."""
    return _MESSAGE_HEADER.pack(MESSAGE_DATA, subscription_id, log_time_ns) + payload


def service_call_response(service_id: int, call_id: int, encoding: str, payload: bytes) -> bytes:
    """Service Call Response (0x03)."""
    name = encoding.encode()
    return struct.pack("<BIII", SERVICE_CALL_RESPONSE, service_id, call_id, len(name)) + name \
        + payload


def parse_text(message: str) -> dict[str, Any]:
    """A client JSON message: an object with a string `op`."""
    try:
        data = json.loads(message)
    except ValueError as exc:
        raise ProtocolViolation(f"not JSON: {exc}") from None
    if not isinstance(data, dict) or not isinstance(data.get("op"), str):
        raise ProtocolViolation("a text message is a JSON object with a string op")
    return data


def parse_binary(message: bytes) -> ClientData | ServiceCall:
    """A client binary message: Client Message Data or Service Call Request."""
    if not message:
        raise ProtocolViolation("empty binary message")
    opcode = message[0]
    if opcode == CLIENT_MESSAGE_DATA and len(message) >= _CLIENT_HEADER.size:
        _, channel_id = _CLIENT_HEADER.unpack_from(message)
        return ClientData(channel_id, bytes(message[_CLIENT_HEADER.size:]))
    if opcode == SERVICE_CALL_REQUEST and len(message) >= _SERVICE_HEADER.size:
        _, service_id, call_id, length = _SERVICE_HEADER.unpack_from(message)
        start = _SERVICE_HEADER.size
        if len(message) < start + length:
            raise ProtocolViolation("service call request shorter than its encoding length")
        encoding = bytes(message[start:start + length]).decode("utf-8", "replace")
        return ServiceCall(service_id, call_id, encoding, bytes(message[start + length:]))
    raise ProtocolViolation(f"unknown or short binary message (opcode {opcode})")


def ids(items: Any, key: str) -> list[int]:
    """The integer `key` of each object in a list (ProtocolViolation otherwise)."""
    if not isinstance(items, list):
        raise ProtocolViolation("expected a list")
    out = []
    for item in items:
        value = item.get(key) if isinstance(item, dict) else item if key == "" else None
        if not isinstance(value, int) or isinstance(value, bool) or not 0 <= value < 2**32:
            raise ProtocolViolation(f"{key or 'id'} must be a 32-bit unsigned integer")
        out.append(value)
    return out
