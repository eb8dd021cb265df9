"""`FoxgloveSession`: one Foxglove WebSocket client — subscriptions, and control if allowed.

Control (Teleop panel Twists, services, setting parameters) is only offered to a session
the access layer let change the robot (`may_control`): `--foxglove-control` given, the
Origin the server's own (or listed), and the token when one is set. Others only watch; what
they try anyway is answered with an error status and changes nothing.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import time
from collections import deque
from typing import TYPE_CHECKING, Any

from p3dx_web.control.arbiter import FOXGLOVE
from p3dx_web.control.controller import CommandRefused, consume
from p3dx_web.foxglove import services, wsproto
from p3dx_web.link.robot_link import LinkClosed

if TYPE_CHECKING:
    from p3dx_web.foxglove.hub import FoxgloveHub

OUTBOX_SIZE = 1024
"""Messages waiting for a slow client; data beyond it is dropped (oldest first)."""
TWIST_TOPICS = frozenset({"/cmd_vel"})
TWIST_SCHEMAS = frozenset({"geometry_msgs/Twist", "geometry_msgs/msg/Twist"})
RATE_WINDOW = 5
WARN_EVERY = 2.0
"""s between repeats of the same refusal status."""


class FoxgloveSession:
    """One client: its subscriptions, its advertised channels, and its outbox."""

    def __init__(self, hub: FoxgloveHub, *, may_control: bool, command_timeout: float) -> None:
        self.hub = hub
        self.may_control = may_control
        self.subscriptions: dict[int, int] = {}
        """channel id → the client's subscription id."""
        self.client_channels: dict[int, tuple[str, str, str]] = {}
        """client channel id → (topic, encoding, schema name)."""
        self.outbox: deque[str | bytes] = deque()
        self.dropped = 0
        self._wake = asyncio.Event()
        self._closed = False
        self._timeout = command_timeout
        self._twist_times: deque[float] = deque(maxlen=RATE_WINDOW)
        self._warned: dict[str, float] = {}
        self._commanded = False

    # ---- outgoing ----

    def send_text(self, message: str) -> None:
        """Queue a control message (never dropped)."""
        self.outbox.append(message)
        self._wake.set()

    def send_data(self, channel_id: int, log_time_ns: int, payload: bytes) -> None:
        """Queue a message for a subscribed channel (dropped when the client lags)."""
        subscription = self.subscriptions.get(channel_id)
        if subscription is None:
            return
        if len(self.outbox) >= OUTBOX_SIZE:
            self.dropped += 1
            return
        self.outbox.append(wsproto.message_data(subscription, log_time_ns, payload))
        self._wake.set()

    async def next_outgoing(self) -> str | bytes | None:
        """The next message to send (None once closed)."""
        while not self.outbox:
            if self._closed:
                return None
            self._wake.clear()
            await self._wake.wait()
        return self.outbox.popleft()

    def close(self) -> None:
        """End the session's sender; any command it held stops at once."""
        self._closed = True
        self._wake.set()
        self.release_commands()

    def warn(self, key: str, level: int, message: str) -> None:
        """A status line, at most once every WARN_EVERY seconds per key."""
        now = time.monotonic()
        if now - self._warned.get(key, -math.inf) >= WARN_EVERY:
            self._warned[key] = now
            self.send_text(wsproto.status(level, message))

    # ---- incoming ----

    async def handle_text(self, message: str) -> None:
        """One JSON message from the client."""
        try:
            data = wsproto.parse_text(message)
            op = data["op"]
            if op == "subscribe":
                self._subscribe(data.get("subscriptions"))
            elif op == "unsubscribe":
                dropped = set(wsproto.ids(data.get("subscriptionIds"), ""))
                self.subscriptions = {c: s for c, s in self.subscriptions.items()
                                      if s not in dropped}
                self.hub.subscriptions_changed()
            elif op == "advertise":
                self._advertise(data.get("channels"))
            elif op == "unadvertise":
                for channel in wsproto.ids(data.get("channelIds"), ""):
                    if self.client_channels.pop(channel, ("",))[0] in TWIST_TOPICS:
                        self.release_commands()
            elif op == "getParameters":
                names = data.get("parameterNames") or []
                self.send_text(services.parameter_values(self.hub.controller, names,
                                                         data.get("id")))
            elif op == "setParameters":
                await self._set_parameters(data)
            else:
                self.warn(f"op:{op}", wsproto.WARNING, f"unsupported operation {op!r}")
        except wsproto.ProtocolViolation as exc:
            self.warn("protocol", wsproto.ERROR, f"protocol error: {exc}")

    async def handle_binary(self, message: bytes) -> None:
        """Client Message Data (a Twist) or a Service Call Request."""
        try:
            parsed = wsproto.parse_binary(message)
        except wsproto.ProtocolViolation as exc:
            self.warn("protocol", wsproto.ERROR, f"protocol error: {exc}")
            return
        if isinstance(parsed, wsproto.ServiceCall):
            self.send_text_or_bytes(await services.call(self, parsed))
            return
        channel = self.client_channels.get(parsed.channel_id)
        if channel is None:
            self.warn("channel", wsproto.ERROR, f"channel {parsed.channel_id} not advertised")
            return
        self._twist(parsed.payload)

    def send_text_or_bytes(self, message: str | bytes) -> None:
        """Queue a service answer (never dropped)."""
        self.outbox.append(message)
        self._wake.set()

    def _subscribe(self, subscriptions: Any) -> None:
        if not isinstance(subscriptions, list):
            raise wsproto.ProtocolViolation("subscriptions must be a list")
        channel_ids = wsproto.ids(subscriptions, "channelId")
        subscription_ids = wsproto.ids(subscriptions, "id")
        known = {channel.id for channel in self.hub.channels}
        for channel, subscription in zip(channel_ids, subscription_ids, strict=True):
            if channel in known and subscription not in self.subscriptions.values():
                self.subscriptions[channel] = subscription
        self.hub.subscriptions_changed()

    def _advertise(self, channels: Any) -> None:
        if not self.may_control:
            self.warn("control", wsproto.ERROR, services.NO_CONTROL)
            return
        if not isinstance(channels, list):
            raise wsproto.ProtocolViolation("channels must be a list")
        for channel, entry in zip(wsproto.ids(channels, "id"), channels, strict=True):
            topic, encoding = entry.get("topic"), entry.get("encoding")
            schema = entry.get("schemaName")
            if topic not in TWIST_TOPICS or schema not in TWIST_SCHEMAS or encoding != "json":
                self.warn(f"adv:{topic}", wsproto.WARNING,
                          f"only {', '.join(sorted(TWIST_TOPICS))} as JSON geometry_msgs/Twist "
                          f"is taken (got {topic!r}, {encoding!r}, {schema!r})")
                continue
            self.client_channels[channel] = (topic, encoding, schema)

    def _twist(self, payload: bytes) -> None:
        """A Teleop panel message: into the arbiter as the `foxglove` source."""
        twist = _parse_twist(payload)
        if twist is None:
            self.warn("twist", wsproto.ERROR, "not a geometry_msgs/Twist: expected "
                      '{"linear": {"x": m/s}, "angular": {"z": rad/s}} with finite numbers')
            return
        self._check_rate()
        if not self.hub.take_seat(self, self._timeout):
            self.warn("seat", wsproto.WARNING, "another Foxglove client is driving: its "
                      "commands go on until it stops (or they lapse); nothing was sent")
            return
        settings = self.hub.controller.settings
        linear, angular = twist
        if abs(linear) > settings.max_linear or abs(angular) > settings.max_angular:
            self.warn("clamp", wsproto.INFO, f"command clamped to the server limits "
                      f"({settings.max_linear} m/s, {settings.max_angular} rad/s)")
        try:
            self._commanded = True  # the arbiter clamps it to those limits
            consume(self.hub.controller.command(FOXGLOVE, linear, angular))
        except CommandRefused as exc:  # the safety model's blocker, as REST answers it
            self.warn("refused", wsproto.WARNING, f"command refused ({exc.code}): {exc}")
        except LinkClosed as exc:
            self.warn("refused", wsproto.WARNING, f"command refused (link_down): {exc}")

    def _check_rate(self) -> None:
        """Tell the operator when the panel publishes slower than the command timeout."""
        now = time.monotonic()
        self._twist_times.append(now)
        if len(self._twist_times) < 2:
            return
        interval = (self._twist_times[-1] - self._twist_times[0]) / (len(self._twist_times) - 1)
        if interval > 0.8 * self._timeout:
            self.warn("rate", wsproto.WARNING, (
                f"the Teleop panel publishes every {interval:.2f} s ({1 / interval:.1f} Hz), "
                f"slower than the server's {self._timeout} s command timeout: the robot stops "
                f"between messages. In the panel's settings set Publish rate to at least "
                f"{math.ceil(2 / self._timeout)} Hz (or start the server with a longer "
                "--command-timeout)."))

    def release_commands(self) -> None:
        """This client stopped commanding: its source ends at once (zero goes out)."""
        if not self._commanded:
            return
        self._commanded = False
        if not self.hub.leave_seat(self):
            return  # another session drives: its command stands
        with contextlib.suppress(Exception):
            self.hub.controller.release(FOXGLOVE)

    async def _set_parameters(self, data: dict[str, Any]) -> None:
        if not self.may_control:
            self.warn("control", wsproto.ERROR, services.NO_CONTROL)
            self.send_text(services.parameter_values(self.hub.controller, [], data.get("id")))
            return
        for level, message in await services.set_parameters(self.hub.controller,
                                                            data.get("parameters")):
            self.send_text(wsproto.status(level, message))
        self.send_text(services.parameter_values(self.hub.controller, [], data.get("id")))


def _parse_twist(payload: bytes) -> tuple[float, float] | None:
    """(linear.x, angular.z) from a JSON Twist; None if it is not one."""
    try:
        data = json.loads(payload)
        linear, angular = data["linear"]["x"], data["angular"]["z"]
    except (ValueError, TypeError, KeyError):
        return None
    values = (linear, angular)
    if not all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
               for v in values):
        return None
    return float(linear), float(angular)
