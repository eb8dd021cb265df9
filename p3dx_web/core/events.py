"""One typed stream of robot events, and the bus that hands it to every output.

python-can's Notifier/Listener shape: the controller publishes frozen events (from the link
thread or the event loop), the `EventBus` delivers each, in order, on the asyncio loop thread
to every registered `Listener` that accepts its class. Outputs — the WebSocket fan-out, the
teleop hub, the 3D scene, a recorder, Foxglove, ROS 2 — are listeners in modules of their own;
none of them touches the link or another output. A listener must not block: one that does I/O
keeps its own bounded queue (and thread) and drops what it cannot keep up with.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import threading
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar, Literal, Protocol

from protocol import Request, Response

if TYPE_CHECKING:
    from p3dx_web.safety.knowledge import BoardState

log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class Event:
    """Base of every event: `stamp` is the wall-clock (Unix) time it happened."""

    stamp: float


@dataclass(frozen=True, slots=True)
class Odometry(Event):
    """One status answer as the API's odometry message (exactly what `/ws/odometry` sends);
    `held`: no status answer came for a while, and this is the host pose held (`stale`, no
    twist), sent at a low rate so consumers keep a pose in every mode (nothing steps on it)."""

    message: dict[str, Any]
    held: bool = False
    _encoded: list[str] = field(default_factory=list, compare=False, repr=False)

    @property
    def encoded(self) -> str:
        """The message as JSON text, encoded once however many outputs ask."""
        if not self._encoded:
            self._encoded.append(json.dumps(self.message))
        return self._encoded[0]


@dataclass(frozen=True, slots=True)
class StateChanged(Event):
    """Mode, connection, e-stop, hazard or driver may have changed; `board` is the safety
    model's snapshot at that moment (None from a replay's narration)."""

    board: BoardState | None = None


@dataclass(frozen=True, slots=True)
class ModeChanged(Event):
    """The inferred firmware mode changed (`RobotMode` values)."""

    mode: str
    previous: str


@dataclass(frozen=True, slots=True)
class LinkStatus(Event):
    """The serial link came up or went down (reason: the OS error, when there is one)."""

    connected: bool
    url: str
    reason: str | None = None


@dataclass(frozen=True, slots=True)
class EstopChanged(Event):
    """The server's e-stop latch was set or released, and by whom."""

    latched: bool
    source: str | None


@dataclass(frozen=True, slots=True)
class LinkNotice(Event):
    """An unsolicited frame from the board (fault pin, UART error), as `LinkEvent.as_dict()`."""

    event: dict[str, Any]


@dataclass(frozen=True, slots=True)
class WireFrame(Event):
    """Bytes on the wire: "tx" one frame or filler as written; "rx" a chunk as read.

    `ok` is True for an rx chunk that is exactly one frame with a good CRC (and for every tx).
    """

    direction: Literal["tx", "rx"]
    data: bytes
    ok: bool


@dataclass(frozen=True, slots=True)
class Exchange(Event):
    """One request and the board's decoded answer (None: no answer came in time)."""

    request: Request
    answer: Response | None


@dataclass(frozen=True, slots=True)
class CommandSent(Event):
    """A Run_SetVelocity that went out and was answered, with the source it came from."""

    linear: float
    angular: float
    source: str | None


@dataclass(frozen=True, slots=True)
class ConfigAccepted(Event):
    """The firmware accepted a configuration ("robot", "pid" or "led"; firmware field names)."""

    kind: Literal["robot", "pid", "led"]
    values: dict[str, Any]


@dataclass(frozen=True, slots=True)
class OdometryOrigin(Event):
    """The host estimate's whole state (`HostOdometry.state()`), so that a replay continues
    from it exactly: at a recording's start, after a reset, after the link lost sight of the
    board. `reason` says which; `mode` is the firmware mode then; `first_status` whether the
    next status answer is the first since link-up (its `delta_ms` is then not believed);
    `seq` the last odometry message's sequence number."""

    reason: str
    state: dict[str, Any]
    mode: str
    first_status: bool
    seq: int


class Listener(Protocol):
    """An output: `on_event` runs on the loop thread and must not block; `stop` once at the end."""

    accepts: tuple[type[Event], ...]
    """The event classes it wants; an empty tuple means every event."""

    def on_event(self, event: Event) -> None:
        """Take one event (quickly: queue it if there is work to do)."""

    def stop(self) -> None:
        """Release what the listener holds; no more events follow."""


class EventBus:
    """Delivers published events, in order, on one asyncio loop to every accepting listener."""

    EVERYTHING: ClassVar[tuple[type[Event], ...]] = ()

    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        self._loop = loop
        self._listeners: list[Listener] = []
        self._by_kind: dict[type[Event], tuple[Listener, ...]] = {}
        self._lock = threading.Lock()
        self.muted = False
        """While True, publish drops every event (a replay fast-forwarding to a seek)."""

    @property
    def listeners(self) -> tuple[Listener, ...]:
        """The registered listeners, in registration order."""
        return tuple(self._listeners)

    def add_listener(self, listener: Listener) -> None:
        """Register listener; it gets every later event it accepts."""
        with self._lock:
            self._listeners.append(listener)
            self._by_kind = {}

    def remove_listener(self, listener: Listener) -> None:
        """Unregister listener and stop it (no-op if it is not registered)."""
        with self._lock:
            if listener not in self._listeners:
                return
            self._listeners.remove(listener)
            self._by_kind = {}
        _stop(listener)

    def stop(self) -> None:
        """Remove and stop every listener (last registered first)."""
        for listener in reversed(self.listeners):
            self.remove_listener(listener)

    def wants(self, kind: type[Event]) -> bool:
        """Whether any listener accepts kind: a cheap check before building a costly event
        (never while muted: nothing would be delivered)."""
        return not self.muted and bool(self._targets(kind))

    def publish(self, event: Event) -> None:
        """Deliver event on the loop thread (from any thread; dropped if the loop is closed)."""
        if self.muted or not self._targets(type(event)):
            return
        try:
            running = asyncio.get_running_loop()
        except RuntimeError:
            running = None
        if running is self._loop:
            self._deliver(event)
            return
        with contextlib.suppress(RuntimeError):  # a closed loop: the server is stopping
            self._loop.call_soon_threadsafe(self._deliver, event)

    def _targets(self, kind: type[Event]) -> tuple[Listener, ...]:
        targets = self._by_kind.get(kind)
        if targets is None:
            with self._lock:
                targets = tuple(
                    listener for listener in self._listeners
                    if not listener.accepts or issubclass(kind, listener.accepts)
                )
                self._by_kind[kind] = targets
        return targets

    def _deliver(self, event: Event) -> None:
        for listener in self._targets(type(event)):
            try:
                listener.on_event(event)
            except Exception:  # one output must never stop the others or the stream
                log.exception("event listener %r failed on %s", listener, type(event).__name__)


def _stop(listener: Listener) -> None:
    try:
        listener.stop()
    except Exception:
        log.exception("event listener %r failed to stop", listener)


def now() -> float:
    """The wall-clock stamp events carry."""
    return time.time()
