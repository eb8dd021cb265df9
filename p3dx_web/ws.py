"""WebSockets: `/ws/odometry` (fan-out, bounded queue per client) and `/ws/teleop` (drive).

An odometry client that stops reading loses the oldest messages (its queue is bounded) and,
once one send has been stuck for `SLOW_CLIENT_TIMEOUT` s, is dropped; nobody else waits for it.
Teleop clients get state messages (mode, e-stop, driver, connected, stalled) and an
`{"type": "event", "kind": "fault_pin" | "uart_error", ...}` for each unsolicited frame.
Who may connect is decided before either handler runs, by `access.AccessMiddleware`.
Both are listeners of the controller's event bus (`events.py`): `OdometryFanout` and
`TeleopHub`, registered once in the app's lifespan.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import uuid
from typing import Any

from fastapi import APIRouter, WebSocket, WebSocketDisconnect
from pydantic import ValidationError

from . import events
from .command import TELEOP, DriverSeat
from .link import LinkClosed
from .robot import CommandRefused, RobotController, consume
from .schemas import VelocityRequest

router = APIRouter(tags=["websocket"])
ODOMETRY_QUEUE_SIZE = 16
MAX_TELEOP_MESSAGE = 1024
SLOW_CLIENT_TIMEOUT = 5.0
"""s a single odometry send may stay blocked (the client stopped reading) before it is dropped."""


class OdometryFanout:
    """A bus listener: each odometry message, encoded once, into every client's bounded queue."""

    accepts: tuple[type[events.Event], ...] = (events.Odometry,)

    def __init__(self) -> None:
        self._queues: set[asyncio.Queue[str]] = set()

    @property
    def clients(self) -> int:
        """How many odometry streams are being fed."""
        return len(self._queues)

    def subscribe(self) -> asyncio.Queue[str]:
        """A bounded queue of encoded odometry messages (the oldest dropped when full)."""
        queue: asyncio.Queue[str] = asyncio.Queue(ODOMETRY_QUEUE_SIZE)
        self._queues.add(queue)
        return queue

    def unsubscribe(self, queue: asyncio.Queue[str]) -> None:
        """Stop feeding queue."""
        self._queues.discard(queue)

    def on_event(self, event: events.Event) -> None:
        """Queue the message for every client (the oldest is dropped for a full queue)."""
        assert isinstance(event, events.Odometry)
        if not self._queues:
            return
        encoded = event.encoded
        for queue in self._queues:
            if queue.full():
                queue.get_nowait()
            queue.put_nowait(encoded)

    def stop(self) -> None:
        """Feed nobody any more."""
        self._queues.clear()


@router.websocket("/ws/odometry")
async def odometry_stream(websocket: WebSocket) -> None:
    """Push every new odometry message (with the commanded velocity) to this client."""
    fanout: OdometryFanout = websocket.app.state.odometry_fanout
    await websocket.accept()
    queue = fanout.subscribe()
    sender = asyncio.create_task(_send_odometry(websocket, queue))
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
        fanout.unsubscribe(queue)
        await _cancel(sender, receiver)


async def _send_odometry(websocket: WebSocket, queue: asyncio.Queue[str]) -> None:
    """Send queued messages; TimeoutError once one send stays stuck too long (dropped)."""
    while True:
        message = await queue.get()
        async with asyncio.timeout(SLOW_CLIENT_TIMEOUT):
            await websocket.send_text(message)


async def _cancel(*tasks: asyncio.Task[Any] | None) -> None:
    """Cancel tasks and wait for them, whatever they ended with."""
    for task in tasks:
        if task is not None:
            task.cancel()
    for task in tasks:
        if task is not None:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await task


class TeleopHub:
    """Teleop clients, the driver seat, and the state message each of them is sent.

    A bus listener: every `StateChanged` sends each client a fresh state message, every
    `LinkNotice` an event message.
    """

    accepts: tuple[type[events.Event], ...] = (events.StateChanged, events.LinkNotice)

    def __init__(self, controller: RobotController) -> None:
        self.controller = controller
        self.seat = DriverSeat()
        self.outboxes: dict[str, asyncio.Queue[dict[str, Any]]] = {}

    def on_event(self, event: events.Event) -> None:
        """State change → state message; unsolicited frame → event message."""
        if isinstance(event, events.LinkNotice):
            self.broadcast_event(event.event)
        else:
            self.broadcast()

    def stop(self) -> None:
        """Nothing held beyond the clients' own sockets."""

    def state_for(self, client: str) -> dict[str, Any]:
        """The state message as client sees it."""
        controller = self.controller
        emergency = controller.emergency_state()
        return {
            "type": "state", "mode": controller.mode.value,
            "emergency": emergency["active"], "emergency_source": emergency["source"],
            "driver": self.seat.driver, "you": client, "you_drive": self.seat.driver == client,
            "connected": controller.link.connected,
            "stalled": controller.link.stats.stalled,
            "warnings": controller.warnings(),
        }

    def broadcast(self) -> None:
        """Queue a fresh state message for every client."""
        self.controller.driver = self.seat.driver
        for client, outbox in self.outboxes.items():
            outbox.put_nowait(self.state_for(client))

    def broadcast_event(self, event: dict[str, Any]) -> None:
        """Tell every client about an unsolicited frame from the board (fault pin, UART error)."""
        for outbox in self.outboxes.values():
            outbox.put_nowait({"type": "event", **event})

    def join(self, client: str) -> asyncio.Queue[dict[str, Any]]:
        """Register client (it drives if nobody does) and tell everyone."""
        outbox: asyncio.Queue[dict[str, Any]] = asyncio.Queue()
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
