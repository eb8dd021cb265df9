"""WebSockets: `/ws/odometry` (fan-out, bounded feed per client) and `/ws/teleop` (drive).

An odometry client that stops reading loses the oldest messages (its queue is bounded) and,
once one send has been stuck for `SLOW_CLIENT_TIMEOUT` s, is dropped; nobody else waits for it.
Teleop clients get state messages (mode, e-stop, driver, connected, stalled) and an
`{"type": "event", "kind": "fault_pin" | "uart_error", ...}` for each unsolicited frame, and
`{"type": "history", ...}`: the recent link, stall, mode, e-stop and board events on connect,
then each new one.
Who may connect is decided before either handler runs, by `access.AccessMiddleware`.
Both are listeners of the controller's event bus (`events.py`): `OdometryFanout` and
`TeleopHub`, registered once in the app's lifespan.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import uuid
from collections import deque
from typing import Any

from fastapi import APIRouter, WebSocket, WebSocketDisconnect
from pydantic import ValidationError

from p3dx_web.control.arbiter import TELEOP, DriverSeat
from p3dx_web.control.controller import CommandRefused, RobotController, consume
from p3dx_web.core import events
from p3dx_web.core.schemas import VelocityRequest
from p3dx_web.link.robot_link import LinkClosed
from p3dx_web.safety.knowledge import BoardState

router = APIRouter(tags=["websocket"])
ODOMETRY_QUEUE_SIZE = 16
MAX_TELEOP_MESSAGE = 1024
MIN_ODOMETRY_HZ, MAX_ODOMETRY_HZ = 0.1, 1000.0
"""The `max_hz` a client may ask for: a message at least every 10 s, and at most a rate the
link never polls near."""
SLOW_CLIENT_TIMEOUT = 5.0
"""s a single odometry send may stay blocked (the client stopped reading) before it is dropped."""
WATCHDOG_PERIOD = 1.0
"""s between checks for stuck odometry sends (so a stuck client goes within 5–6 s)."""


class OdometryFeed:
    """One client's bounded backlog of encoded messages (the oldest drops out when full),
    optionally thinned to at most one message a `period`, always ending on the newest.

    The fan-out's per-client, per-message work is a deque append and, when the client's
    sender is idle, one future set; the sender is the client's only task."""

    __slots__ = ("backlog", "flush", "next_at", "pending", "period", "sender", "sending_since",
                 "waiter")

    def __init__(self, max_hz: float | None = None) -> None:
        """max_hz: at most this many messages a second, or every message (None)."""
        self.backlog: deque[str] = deque(maxlen=ODOMETRY_QUEUE_SIZE)
        self.period = 0.0 if max_hz is None else 1.0 / max_hz
        self.next_at = -math.inf
        """Loop time the next message may be taken."""
        self.pending: str | None = None
        """The newest message held back by the rate, sent at `next_at` unless a newer comes."""
        self.flush: asyncio.TimerHandle | None = None
        self.waiter: asyncio.Future[None] | None = None
        self.sending_since: float | None = None
        """Loop time the send in progress started (None between sends): for the watchdog."""
        self.sender: asyncio.Task[None] | None = None

    def put(self, text: str, now: float) -> None:
        """Add one message, or within `period` of the last one taken hold it (the newest
        held goes out when the period ends, so the last message is never lost); loop thread
        only."""
        if now >= self.next_at:
            self.pending = None
            self._take(text, now)
            return
        self.pending = text
        if self.flush is None:
            self.flush = asyncio.get_running_loop().call_at(self.next_at, self._flush)

    def close(self) -> None:
        """Send nothing held back any more."""
        if self.flush is not None:
            self.flush.cancel()
            self.flush = None
        self.pending = None

    def _flush(self) -> None:
        self.flush = None
        text, self.pending = self.pending, None
        if text is not None:
            self._take(text, asyncio.get_running_loop().time())

    def _take(self, text: str, now: float) -> None:
        if self.flush is not None:
            self.flush.cancel()
            self.flush = None
        if self.period:
            # on schedule: the next slot one period on (no drift); after a pause: from now
            late = now - self.next_at >= self.period
            self.next_at = now + self.period if late else self.next_at + self.period
        self.backlog.append(text)
        waiter = self.waiter
        if waiter is not None:
            self.waiter = None
            if not waiter.done():
                waiter.set_result(None)

    async def get(self) -> str:
        """The oldest message, waiting for one if there is none."""
        backlog = self.backlog
        while not backlog:
            self.waiter = asyncio.get_running_loop().create_future()
            await self.waiter
        return backlog.popleft()


class OdometryFanout:
    """A bus listener: each odometry message, encoded once, into every client's feed.

    Instead of a timeout per send, one check per `WATCHDOG_PERIOD` drops a client whose send
    has been stuck for `SLOW_CLIENT_TIMEOUT` s (its sender task is cancelled)."""

    accepts: tuple[type[events.Event], ...] = (events.Odometry,)

    def __init__(self) -> None:
        self._feeds: set[OdometryFeed] = set()
        self._next_check = 0.0

    @property
    def clients(self) -> int:
        """How many odometry streams are being fed."""
        return len(self._feeds)

    def subscribe(self, max_hz: float | None = None) -> OdometryFeed:
        """A new client's feed (every message, or at most max_hz a second)."""
        feed = OdometryFeed(max_hz)
        self._feeds.add(feed)
        return feed

    def unsubscribe(self, feed: OdometryFeed) -> None:
        """Stop feeding feed."""
        self._feeds.discard(feed)
        feed.close()

    def on_event(self, event: events.Event) -> None:
        """Put the message, encoded once, in every client's feed."""
        assert isinstance(event, events.Odometry)
        feeds = self._feeds
        if not feeds:
            return
        encoded = event.encoded
        now = asyncio.get_running_loop().time()
        for feed in feeds:
            feed.put(encoded, now)
        if now >= self._next_check:
            self._next_check = now + WATCHDOG_PERIOD
            self.drop_stuck(now)

    def drop_stuck(self, now: float) -> None:
        """Cancel the sender of every client whose send has been stuck too long."""
        for feed in self._feeds:
            since = feed.sending_since
            if since is not None and now - since > SLOW_CLIENT_TIMEOUT and feed.sender:
                feed.sender.cancel()

    def stop(self) -> None:
        """Feed nobody any more."""
        for feed in self._feeds:
            feed.close()
        self._feeds.clear()


@router.websocket("/ws/odometry")
async def odometry_stream(websocket: WebSocket) -> None:
    """Push every new odometry message (with the commanded velocity) to this client, or with
    `?max_hz=N` at most N a second (a display that needs no more: the dashboard asks 20)."""
    fanout: OdometryFanout = websocket.app.state.odometry_fanout
    await websocket.accept()
    try:
        max_hz = odometry_rate(websocket.query_params.get("max_hz"))
    except ValueError as error:
        await websocket.close(code=1008, reason=str(error))
        return
    feed = fanout.subscribe(max_hz)
    sender = feed.sender = asyncio.create_task(_send_odometry(websocket, feed))
    receiver: asyncio.Task[Any] | None = None
    try:
        while True:  # one task per message the client sends (rare), none per odometry message
            receiver = asyncio.create_task(websocket.receive())
            done, _ = await asyncio.wait({sender, receiver}, return_when=asyncio.FIRST_COMPLETED)
            if sender in done or receiver.result()["type"] == "websocket.disconnect":
                return  # a client that stopped reading, a failed send, or one that left
    except (WebSocketDisconnect, RuntimeError):
        pass
    finally:
        fanout.unsubscribe(feed)
        await _cancel(sender, receiver)


def odometry_rate(text: str | None) -> float | None:
    """`max_hz` of `/ws/odometry` as a rate (None: every message); ValueError if not one.
    The reason quotes at most 16 characters of the text: a close reason holds 123 bytes."""
    if text is None:
        return None
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not MIN_ODOMETRY_HZ <= value <= MAX_ODOMETRY_HZ:  # NaN and inf fail too
        shown = repr(text[:16]) + ("…" if len(text) > 16 else "")
        raise ValueError(f"max_hz must be a number from {MIN_ODOMETRY_HZ:g} to "
                         f"{MAX_ODOMETRY_HZ:g}, got {shown}")
    return value


async def _send_odometry(websocket: WebSocket, feed: OdometryFeed) -> None:
    """Send the feed's messages; the fan-out's watchdog cancels a send stuck too long."""
    loop = asyncio.get_running_loop()
    send = websocket.send_text
    while True:
        message = await feed.get()
        feed.sending_since = loop.time()
        await send(message)
        feed.sending_since = None


async def _cancel(*tasks: asyncio.Task[Any] | None) -> None:
    """Cancel tasks and wait for them, whatever they ended with."""
    for task in tasks:
        if task is not None:
            task.cancel()
    for task in tasks:
        if task is not None:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await task


HISTORY_SIZE = 50
"""Entries of recent history a teleop client gets when it connects (the page shows 30)."""


class TeleopHub:
    """Teleop clients, the driver seat, the state message each of them is sent, and the
    recent history of what happened (link, stall, mode, e-stop, board events).

    A bus listener: every `StateChanged` sends each client a fresh state message, every
    `LinkNotice` an event message; each history entry goes to every client as it happens
    (`{"type": "history", "events": [entry]}`), and a client that connects gets the whole
    recent history first, oldest first. Entries carry `seq` (rising) and the messages `boot`
    (this server's run), so a page that reconnects shows each entry once.
    """

    accepts: tuple[type[events.Event], ...] = (
        events.StateChanged, events.LinkNotice, events.ModeChanged, events.EstopChanged,
        events.LinkStatus)

    def __init__(self, controller: RobotController) -> None:
        self.controller = controller
        self.seat = DriverSeat()
        self.outboxes: dict[str, asyncio.Queue[dict[str, Any]]] = {}
        self.history: deque[dict[str, Any]] = deque(maxlen=HISTORY_SIZE)
        self.boot = uuid.uuid4().hex[:8]
        self._seq = 0
        self._stalled = False

    def on_event(self, event: events.Event) -> None:
        """State change → state message; unsolicited frame → event message; each of them,
        a mode change, an e-stop and a link change → a history entry."""
        if isinstance(event, events.LinkNotice):
            self.remember(event.stamp, {"kind": "board", "event": event.event})
            self.broadcast_event(event.event)
        elif isinstance(event, events.ModeChanged):
            self.remember(event.stamp, {"kind": "mode", "mode": event.mode,
                                        "previous": event.previous})
        elif isinstance(event, events.EstopChanged):
            self.remember(event.stamp, {"kind": "estop", "latched": event.latched,
                                        "source": event.source})
        elif isinstance(event, events.LinkStatus):
            self.remember(event.stamp, {"kind": "link", "connected": event.connected,
                                        "reason": event.reason})
        else:
            link = self.controller.link
            stalled = bool(link.stats.stalled)
            if not link.connected:
                self._stalled = False  # the link entry says it; a new link starts afresh
            elif stalled != self._stalled:
                self._stalled = stalled
                self.remember(event.stamp, {"kind": "stall", "stalled": stalled})
            self.broadcast(getattr(event, "board", None))

    def remember(self, stamp: float, entry: dict[str, Any]) -> None:
        """Add one history entry and send it to every client."""
        self._seq += 1
        entry = {"seq": self._seq, "stamp": stamp, **entry}
        self.history.append(entry)
        message = {"type": "history", "boot": self.boot, "events": [entry]}
        for outbox in self.outboxes.values():
            outbox.put_nowait(message)

    def stop(self) -> None:
        """Nothing held beyond the clients' own sockets."""

    def state_for(self, client: str, board: BoardState | None = None) -> dict[str, Any]:
        """The state message as client sees it (board: the model's snapshot; now if None)."""
        controller = self.controller
        emergency = controller.emergency_state()
        board = board or controller.board_state()
        return {
            "type": "state", "mode": controller.mode.value,
            "emergency": emergency["active"], "emergency_source": emergency["source"],
            "driver": self.seat.driver, "you": client, "you_drive": self.seat.driver == client,
            "connected": controller.link.connected,
            "stalled": controller.link.stats.stalled,
            "warnings": list(board.warnings),
            "blocker": None if board.blocker is None else board.blocker.as_dict(),
            "motion": controller.motion,
        }

    def broadcast(self, board: BoardState | None = None) -> None:
        """Queue a fresh state message for every client."""
        self.controller.driver = self.seat.driver
        if not self.outboxes:
            return
        board = board or self.controller.board_state()  # one snapshot for every client
        for client, outbox in self.outboxes.items():
            outbox.put_nowait(self.state_for(client, board))

    def broadcast_event(self, event: dict[str, Any]) -> None:
        """Tell every client about an unsolicited frame from the board (fault pin, UART error)."""
        for outbox in self.outboxes.values():
            outbox.put_nowait({"type": "event", **event})

    def join(self, client: str) -> asyncio.Queue[dict[str, Any]]:
        """Register client (it drives if nobody does) and tell everyone."""
        outbox: asyncio.Queue[dict[str, Any]] = asyncio.Queue()
        outbox.put_nowait({"type": "history", "boot": self.boot, "events": list(self.history)})
        self.outboxes[client] = outbox
        self.seat.join(client)
        self.broadcast()
        return outbox

    def leave(self, client: str) -> None:
        """Forget client; if it drove, its command stops at once."""
        self.outboxes.pop(client, None)
        if self.seat.leave(client):
            self.controller.release(TELEOP)
        self.broadcast()

    def handle(self, client: str, text: str) -> str | None:
        """Act on one client message; return an error message for a refused one."""
        if len(text) > MAX_TELEOP_MESSAGE:
            return f"message longer than {MAX_TELEOP_MESSAGE} characters"
        try:
            data = json.loads(text, parse_constant=_refuse_constant)
        except ValueError as exc:
            return f"not valid JSON: {exc}"
        if not isinstance(data, dict):
            return "a message is a JSON object"
        if data.get("type") == "take_over" and len(data) == 1:
            if self.seat.take_over(client) is not None:
                self.controller.release(TELEOP)  # the old driver's command ends here
            self.broadcast()
            return None
        try:
            command = VelocityRequest.model_validate(data)
        except ValidationError as exc:
            return "not a velocity command: " + "; ".join(
                f"{'.'.join(map(str, e['loc'])) or 'message'}: {e['msg']}" for e in exc.errors()
            )
        if self.seat.driver != client:
            return "another client is driving; send {\"type\": \"take_over\"} to drive"
        settings = self.controller.settings
        if abs(command.linear) > settings.max_linear or abs(command.angular) > settings.max_angular:
            return (f"beyond the server limits ({settings.max_linear} m/s, "
                    f"{settings.max_angular} rad/s)")
        try:
            consume(self.controller.command(TELEOP, command.linear, command.angular))
        except (CommandRefused, LinkClosed) as exc:
            return str(exc)
        return None


def _refuse_constant(name: str) -> float:
    raise ValueError(f"{name} is not a number")


@router.websocket("/ws/teleop")
async def teleop(websocket: WebSocket) -> None:
    """Drive with `{"linear", "angular"}`; `{"type": "take_over"}`; state pushed back."""
    hub: TeleopHub = websocket.app.state.teleop
    await websocket.accept()
    client = uuid.uuid4().hex[:8]
    outbox = hub.join(client)
    sender = asyncio.create_task(_send_all(websocket, outbox))
    try:
        while True:
            message = await websocket.receive()
            if message["type"] == "websocket.disconnect":
                break
            text = message.get("text")
            error = "binary messages are not commands" if text is None else hub.handle(client, text)
            if error is not None:
                outbox.put_nowait({"type": "error", "message": error})
    except (WebSocketDisconnect, RuntimeError):
        pass
    finally:
        hub.leave(client)
        await _cancel(sender)


async def _send_all(websocket: WebSocket, outbox: asyncio.Queue[dict[str, Any]]) -> None:
    while True:
        await websocket.send_json(await outbox.get())
