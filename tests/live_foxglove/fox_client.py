"""A Foxglove WebSocket protocol v1 client written from the published spec, not the server's code.

JSON text messages carry an `op`; binary Message Data is opcode 0x01, u32 subscription id,
u64 log time (ns), payload; Client Message Data is 0x01, u32 channel id, payload; Service Call
Request 0x02, u32 service id, u32 call id, u32 encoding length, encoding, payload; Service Call
Response 0x03 in the same layout. Integers little-endian.
"""

from __future__ import annotations

import json
import struct
import time
from dataclasses import dataclass, field
from typing import Any

from websockets.sync.client import ClientConnection, connect

SUBPROTOCOL = "foxglove.websocket.v1"


@dataclass
class FoxClient:
    """A connected client and everything it was told."""

    ws: ClientConnection
    server_info: dict[str, Any] = field(default_factory=dict)
    channels: dict[str, dict[str, Any]] = field(default_factory=dict)
    services: dict[str, dict[str, Any]] = field(default_factory=dict)
    statuses: list[dict[str, Any]] = field(default_factory=list)
    texts: list[dict[str, Any]] = field(default_factory=list)
    data: dict[int, list[tuple[int, bytes]]] = field(default_factory=dict)
    responses: dict[int, dict[str, Any]] = field(default_factory=dict)

    @classmethod
    def open(cls, url: str, headers: dict[str, str] | None = None) -> FoxClient:
        """Connect and read until the channels are advertised."""
        ws = connect(url, subprotocols=[SUBPROTOCOL],  # type: ignore[list-item]
                     additional_headers=headers or {}, open_timeout=10)
        client = cls(ws)
        client.pump_until(lambda: bool(client.channels) and (
            bool(client.services) or "services" not in client.server_info["capabilities"]), 10.0)
        return client

    def close(self) -> None:
        """Close the connection."""
        self.ws.close()

    def pump(self, seconds: float) -> None:
        """Read everything that arrives for seconds."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self._read(end - time.monotonic())

    def pump_until(self, condition: Any, timeout: float) -> None:
        """Read until condition() holds (AssertionError after timeout)."""
        end = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > end:
                raise AssertionError("condition not met in time")
            self._read(min(0.2, end - time.monotonic()))

    def _read(self, timeout: float) -> None:
        try:
            message = self.ws.recv(timeout=max(0.01, timeout))
        except TimeoutError:
            return
        if isinstance(message, str):
            data = json.loads(message)
            self.texts.append(data)
            op = data["op"]
            if op == "serverInfo":
                self.server_info = data
            elif op == "advertise":
                for channel in data["channels"]:
                    self.channels[channel["topic"]] = channel
            elif op == "advertiseServices":
                for service in data["services"]:
                    self.services[service["name"]] = service
            elif op == "status":
                self.statuses.append(data)
            elif op == "serviceCallFailure":
                self.responses[data["callId"]] = {"failure": data["message"]}
            return
        opcode = message[0]
        if opcode == 0x01:
            subscription, log_time = struct.unpack_from("<IQ", message, 1)
            self.data.setdefault(subscription, []).append((log_time, bytes(message[13:])))
        elif opcode == 0x03:
            _service, call, length = struct.unpack_from("<III", message, 1)
            payload = bytes(message[13 + length:])
            self.responses[call] = json.loads(payload)

    def subscribe(self, topic: str, subscription: int) -> None:
        """Subscribe to one advertised topic under a chosen subscription id."""
        channel = self.channels[topic]["id"]
        self.send({"op": "subscribe", "subscriptions": [{"id": subscription,
                                                         "channelId": channel}]})

    def send(self, message: dict[str, Any]) -> None:
        """One JSON message."""
        self.ws.send(json.dumps(message))

    def advertise_twist(self, channel: int, topic: str = "/cmd_vel",
                        schema: str = "geometry_msgs/msg/Twist") -> None:
        """Advertise a client channel for Twists, as the Teleop panel does."""
        self.send({"op": "advertise", "channels": [
            {"id": channel, "topic": topic, "encoding": "json", "schemaName": schema}]})

    def publish_twist(self, channel: int, linear: float, angular: float) -> None:
        """One Client Message Data with a JSON Twist."""
        payload = json.dumps({"linear": {"x": linear, "y": 0, "z": 0},
                              "angular": {"x": 0, "y": 0, "z": angular}}).encode()
        self.ws.send(struct.pack("<BI", 0x01, channel) + payload)

    def call(self, service: str, call_id: int, request: dict[str, Any]) -> dict[str, Any]:
        """Call a service with a JSON request; its decoded answer (or {"failure": ...})."""
        service_id = self.services[service]["id"] if service in self.services else 1
        encoding = b"json"
        self.ws.send(struct.pack("<BIII", 0x02, service_id, call_id, len(encoding)) + encoding
                     + json.dumps(request).encode())
        self.pump_until(lambda: call_id in self.responses, 10.0)
        return self.responses[call_id]
