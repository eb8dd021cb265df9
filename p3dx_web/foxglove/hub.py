"""`FoxgloveHub`: the Foxglove live output — a bus listener feeding every connected session.

Channels are the recording's (`recording.channels`): the same topics, schema names and
encodings, so a live view and a recorded file look the same in Foxglove. Status lines tell
the operator what stops the robot (link down, e-stop latched, not configured to move).
Raw wire frames are only taken from the bus while some session subscribes to them.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

from p3dx_web.core import events
from p3dx_web.core.types import Pose
from p3dx_web.foxglove import wsproto
from p3dx_web.foxglove.robot_model import ROBOT, robot_model, robot_spec
from p3dx_web.recording.channels import (
    ORIGIN,
    RECORDED_EVENTS,
    WIRE,
    ChannelSpec,
    channel_specs,
    counters_record,
    records_of,
    truth_record,
)

if TYPE_CHECKING:
    from p3dx_web.control.controller import RobotController
    from p3dx_web.foxglove.session import FoxgloveSession

COUNTERS_PERIOD = 1.0
MODEL_PERIOD = 2.0
"""s between re-sends of the robot model (a new subscriber has it within this)."""
TRUTH_PERIOD = 0.25


@dataclass(frozen=True)
class LiveChannel:
    """A channel as advertised to clients."""

    id: int
    spec: ChannelSpec

    def advertisement(self) -> dict[str, Any]:
        """The channel's entry in an advertise message."""
        spec = self.spec
        return {"id": self.id, "topic": spec.topic, "encoding": spec.message_encoding,
                "schemaName": spec.schema_name, "schemaEncoding": spec.schema_encoding,
                "schema": wsproto.schema_text(spec.schema_encoding, spec.schema_data)}


class _WireTap:
    """Takes raw wire frames from the bus only while a session subscribes to /wire."""

    accepts: tuple[type[events.Event], ...] = (events.WireFrame,)

    def __init__(self, hub: FoxgloveHub) -> None:
        self.hub = hub

    def on_event(self, event: events.Event) -> None:
        """Forward to the hub."""
        self.hub.deliver(event)

    def stop(self) -> None:
        """Nothing held."""


class FoxgloveHub:
    """Bus listener: turns events into channel messages for every subscribed session."""

    accepts: tuple[type[events.Event], ...] = (
        *(kind for kind in RECORDED_EVENTS
          if kind not in (events.WireFrame, events.OdometryOrigin)),  # origins: for replays
        events.StateChanged,
    )

    def __init__(self, controller: RobotController, *,
                 truth: Callable[[], Pose | None] | None = None) -> None:
        self.controller = controller
        self._truth = truth
        """The demo's true pose in the emulator's world (`DemoTruth.world`), or None."""
        specs = [*(spec for spec in channel_specs() if spec.topic != ORIGIN), robot_spec()]
        self.channels = [LiveChannel(i + 1, spec) for i, spec in enumerate(specs)]
        self.by_topic = {channel.spec.topic: channel for channel in self.channels}
        self.sessions: set[FoxgloveSession] = set()
        self.statuses: dict[str, tuple[int, str]] = {}
        self._tap: _WireTap | None = None
        self.driving: FoxgloveSession | None = None
        """The session whose Teleop commands the `foxglove` source carries (one at a time)."""
        self._driving_until = 0.0
        self._subscribed: frozenset[str] = frozenset()
        """Topics some session subscribes to: only their messages are built."""
        self._task: asyncio.Task[None] | None = None

    def start(self) -> None:
        """Start the 1 Hz link-counters (and demo truth) publisher on the running loop."""
        self._task = asyncio.get_running_loop().create_task(self._periodic())

    # ---- sessions ----

    def join(self, session: FoxgloveSession) -> None:
        """A new session: it is told the current status lines."""
        self.sessions.add(session)
        self._update_statuses(force_to=session)

    def take_seat(self, session: FoxgloveSession, hold: float) -> bool:
        """Whether session may drive now: nobody else does, or the other driver's last
        command is older than hold (s, the command timeout). Holding it renews it."""
        now = time.monotonic()
        if self.driving not in (None, session) and now < self._driving_until:
            return False
        self.driving, self._driving_until = session, now + hold
        return True

    def leave_seat(self, session: FoxgloveSession) -> bool:
        """session stopped commanding; True if it was the driver (the seat is free)."""
        if self.driving is not session:
            return False
        self.driving = None
        return True

    def leave(self, session: FoxgloveSession) -> None:
        """A session ended."""
        self.sessions.discard(session)
        self.subscriptions_changed()

    def subscriptions_changed(self) -> None:
        """Build only subscribed topics' messages; take raw wire frames from the bus only
        while somebody subscribes to them."""
        ids = {channel for session in self.sessions for channel in session.subscriptions}
        self._subscribed = frozenset(c.spec.topic for c in self.channels if c.id in ids)
        wanted = WIRE in self._subscribed
        bus = self.controller.bus
        if wanted and self._tap is None:
            self._tap = _WireTap(self)
            bus.add_listener(self._tap)
        elif not wanted and self._tap is not None:
            tap, self._tap = self._tap, None
            bus.remove_listener(tap)

    # ---- the listener ----

    def on_event(self, event: events.Event) -> None:
        """State → status lines; anything recorded → channel messages."""
        if isinstance(event, events.StateChanged):
            self._update_statuses()
            return
        self.deliver(event)

    def deliver(self, event: events.Event) -> None:
        """Send the messages event becomes to every session subscribed to their channels."""
        subscribed = self._subscribed
        if not subscribed:
            return
        for topic, stamp, payload in records_of(event, subscribed.__contains__):
            self.publish(topic, stamp, payload)

    def publish(self, topic: str, stamp: float, payload: bytes) -> None:
        """One message on topic to every subscribed session."""
        channel = self.by_topic[topic].id
        log_time = int(stamp * 1e9)
        for session in self.sessions:
            session.send_data(channel, log_time, payload)

    def stop(self) -> None:
        """Stop the periodic publisher and the wire tap; close every session."""
        if self._task is not None:
            self._task.cancel()
        if self._tap is not None:
            tap, self._tap = self._tap, None
            with contextlib.suppress(Exception):
                self.controller.bus.remove_listener(tap)
        for session in list(self.sessions):
            session.close()

    # ---- status lines ----

    def current_statuses(self) -> dict[str, tuple[int, str]]:
        """What an operator must know now, by status id."""
        controller = self.controller
        found: dict[str, tuple[int, str]] = {}
        if not controller.link.connected:
            found["link"] = (wsproto.ERROR, f"robot link {controller.link.url} is down")
        estop = controller.emergency_state()
        if estop["active"]:
            found["estop"] = (wsproto.WARNING,
                              f"emergency stop active (source: {estop['source']}); "
                              "release it to drive")
        board = controller.board_state()
        if board.blocker is not None and board.blocker.code != "link_down":
            found["blocker"] = (wsproto.WARNING, f"cannot drive: {board.blocker.message}")
        for index, warning in enumerate(board.warnings):
            found[f"warning{index}"] = (wsproto.WARNING, warning)
        return found

    def _update_statuses(self, force_to: FoxgloveSession | None = None) -> None:
        now = self.current_statuses()
        gone = [key for key in self.statuses if key not in now]
        changed = {key: value for key, value in now.items() if self.statuses.get(key) != value}
        self.statuses = now
        for session in ([force_to] if force_to is not None else list(self.sessions)):
            todo = now if session is force_to else changed
            for key, (level, message) in todo.items():
                session.send_text(wsproto.status(level, message, key))
            if gone and session is not force_to:
                session.send_text(wsproto.remove_status(gone))

    async def _periodic(self) -> None:
        last_counters = last_model = 0.0
        while True:
            await asyncio.sleep(TRUTH_PERIOD if self._truth is not None else COUNTERS_PERIOD)
            if not any(session.subscriptions for session in self.sessions):
                continue
            now = time.time()
            if now - last_counters >= COUNTERS_PERIOD:
                last_counters = now
                self.publish(*counters_record(now, asdict(self.controller.link.stats)))
            if now - last_model >= MODEL_PERIOD:
                last_model = now
                self.publish(ROBOT, now, robot_model(now))
            truth = self._truth() if self._truth is not None else None
            if truth is not None:
                self.publish(*truth_record(now, truth.x, truth.y, truth.theta))
