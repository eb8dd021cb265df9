"""Replay: the exchanges of a recording re-derived from its raw frames, played back in time.

`exchanges(path)` walks `/wire` in file order: each tx frame is decoded as the request in
flight, each rx chunk is fed to the current `FrameReader`, and an answer that is not an
unsolicited frame (fault pin, UART error) pairs with the request before it. The `Player`
hands each pair to the controller's `on_exchange` at the recorded pace, so odometry, the
command and the accepted configuration come out of today's decoder and reckoner.
"""

from __future__ import annotations

import bisect
import dataclasses
import json
import logging
import math
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, Protocol

from mcap.exceptions import McapError
from mcap.reader import make_reader
from pydantic import ValidationError

from p3dx_web.control.controller import AcceptedConfig
from p3dx_web.core.events import EventBus, OdometryOrigin
from p3dx_web.core.schemas import LedConfig, PidConfig, RobotConfig
from p3dx_web.odometry.host import HostOdometry
from p3dx_web.recording.channels import COMMAND, CONFIG, EXCHANGE, ODOMETRY, ORIGIN, WIRE
from p3dx_web.safety.mode import ModeTracker, RobotMode
from protocol import (
    DEFAULT_ROBOT,
    FRAME_SIZE,
    FrameReader,
    MessageType,
    ProtocolError,
    Request,
    Response,
    Result,
    decode,
)

log = logging.getLogger(__name__)


class ReplayError(Exception):
    """The file cannot be replayed (not MCAP, empty, truncated, no wire frames)."""


@dataclass(frozen=True, slots=True)
class ReplayedExchange:
    """One request and its answer, stamped with the answer's recorded wall-clock time."""

    stamp: float
    request: Request
    answer: Response | None
    """None: no answer came before the next request went out (a timeout)."""
    source: str | None = None
    """A velocity command's recorded source (/command), when there is one."""


MAGIC = b"\x89MCAP0\r\n"
RECOVER = "recover it with `python -m p3dx_web.recording.recover FILE NEW.mcap`"


def _check_ends(stream: IO[bytes]) -> None:
    """ReplayError unless the file starts and ends with MCAP's magic."""
    if stream.read(len(MAGIC)) != MAGIC:
        raise ReplayError("not an MCAP file (empty, or no MCAP magic at its start)")
    stream.seek(0, 2)
    if stream.tell() < 2 * len(MAGIC):
        raise ReplayError(f"it is cut short (no MCAP footer: killed or disk full?); {RECOVER}")
    stream.seek(-len(MAGIC), 2)
    if stream.read(len(MAGIC)) != MAGIC:
        raise ReplayError(f"it is cut short (no MCAP footer: killed or disk full?); {RECOVER}")
    stream.seek(0)


Wire = list[tuple[float, str, bytes]]
"""(stamp, "tx" | "rx" | "verdict", data): raw frames, and the link's verdicts as b"1"
(answered) or b"0" (no answer in time), in file order (the link thread's order)."""


@dataclass(frozen=True)
class Recording:
    """What a replay takes from a file."""

    odometry: list[tuple[float, dict[str, Any]]]
    """The recorded odometry messages: (stamp, message)."""
    wire: Wire
    config: AcceptedConfig
    """The configuration in force when the file began (its first /config of each kind)."""
    origins: list[tuple[float, OdometryOrigin]]
    """The host estimate's recorded states, by the stamp of the last exchange each took in."""
    sources: dict[int, str]
    """Whose each velocity command was (/command), by its log time in ns."""


def _read(path: Path) -> Recording:
    """What a complete file holds for a replay; ReplayError otherwise."""
    try:
        with path.open("rb") as stream:
            _check_ends(stream)
            reader = make_reader(stream)
            summary = reader.get_summary()
            if summary is None:
                raise ReplayError(f"it has no summary; {RECOVER}")
            odometry: list[tuple[float, dict[str, Any]]] = []
            wire: Wire = []
            config: dict[str, dict[str, Any]] = {}
            origins: list[tuple[float, OdometryOrigin]] = []
            sources: dict[int, str] = {}
            for _schema, channel, message in reader.iter_messages(
                    topics=[WIRE, EXCHANGE, ODOMETRY, CONFIG, ORIGIN, COMMAND],
                    log_time_order=False):
                stamp = message.log_time / 1e9
                if channel.topic == WIRE:
                    frame = json.loads(message.data)
                    wire.append((stamp, frame["direction"], bytes.fromhex(frame["data"])))
                elif channel.topic == EXCHANGE:
                    verdict = json.loads(message.data)
                    exact = float(verdict.get("stamp", stamp))
                    if not math.isfinite(exact):
                        raise ValueError(f"an /exchange stamp is {exact}")
                    wire.append((exact, "verdict", b"1" if verdict["answered"] else b"0"))
                elif channel.topic == ODOMETRY:
                    odometry.append((stamp, json.loads(message.data)))
                elif channel.topic == COMMAND:
                    source = json.loads(message.data)["source"]
                    if source is not None:
                        sources[message.log_time] = str(source)
                elif channel.topic == CONFIG:
                    change = json.loads(message.data)
                    config.setdefault(change["kind"], change["values"])
                else:
                    keyed = _origin(stamp, json.loads(message.data))
                    if keyed is not None:
                        origins.append(keyed)
    except OSError as exc:
        raise ReplayError(exc.strerror or str(exc)) from exc
    except (McapError, ValueError, KeyError, TypeError, EOFError, AssertionError,
            ArithmeticError, struct.error) as exc:
        raise ReplayError(f"not a readable MCAP recording ({exc.__class__.__name__}: {exc})"
                          ) from exc
    if not any(direction != "verdict" for _, direction, _ in wire):
        raise ReplayError("it holds no wire frames (/wire)")
    origins.sort(key=lambda keyed: keyed[0])
    return Recording(odometry, wire, _accepted(config), origins, sources)


def _with_source(item: ReplayedExchange, sources: dict[int, str]) -> ReplayedExchange:
    """item with the source the recording names for it (a velocity command's /command)."""
    source = sources.get(int(item.stamp * 1e9))  # the writer's own log_time of that stamp
    return dataclasses.replace(item, source=source) if source is not None else item


def _origin(stamp: float, value: Any) -> tuple[float, OdometryOrigin] | None:
    """(key, origin) of a recorded origin: key is the stamp of the last exchange it took in
    (its own stamp if none); None, with a warning, for one that cannot be restored."""
    try:
        origin = OdometryOrigin(stamp, str(value["reason"]), dict(value["state"]),
                                RobotMode(value["mode"]).value, bool(value["first_status"]),
                                int(value["seq"]))
        HostOdometry(DEFAULT_ROBOT).restore(origin.state)  # all of it, or refused
        after = origin.state["after"]
        key = stamp if after is None else float(after)
        if not math.isfinite(key):
            raise ValueError(f"after is {key}")
    except (KeyError, TypeError, ValueError, ArithmeticError) as exc:
        log.warning("replay: an /odometry/origin that cannot be restored is skipped (%s: %s)",
                    exc.__class__.__name__, exc)
        return None
    return key, origin


def _accepted(values: dict[str, dict[str, Any]]) -> AcceptedConfig:
    """The recorded configuration by kind (power-up defaults where one is missing or odd)."""
    config = AcceptedConfig()
    for kind, model in (("robot", RobotConfig), ("pid", PidConfig), ("led", LedConfig)):
        if kind in values:
            try:
                setattr(config, kind, model.model_validate(values[kind]).to_message())
            except (ValidationError, ValueError, TypeError):
                log.warning("replay: the recorded %s configuration is not valid; "
                            "using the power-up one", kind)
    return config


def derive(wire: Wire) -> list[ReplayedExchange]:
    """Pair requests and answers from raw tx frames and rx chunks, in order.

    With the link's verdicts (`/exchange`) a request takes the last answer decoded before
    its verdict, or none (a late answer was drained and dropped, a UART error re-sent);
    without them (older files) the first answer after each request."""
    verdicts = any(direction == "verdict" for _, direction, _ in wire)
    reader = FrameReader()
    pending: Request | None = None
    answer: Response | None = None
    out: list[ReplayedExchange] = []
    realigning = False
    for stamp, direction, data in wire:
        if direction == "rx" and realigning:  # the link reads and drops what a filler draws
            realigning = False
            reader.clear()
            continue
        if direction == "verdict":
            if pending is not None:
                out.append(ReplayedExchange(stamp, pending, answer if data == b"1" else None))
            pending = answer = None
        elif direction == "tx":
            if not verdicts and pending is not None:
                out.append(ReplayedExchange(stamp, pending, None))
                pending = None
            realigning = len(data) != FRAME_SIZE  # a filler byte: the window realignment
            if not realigning:
                try:
                    message = decode(data, verify_crc=False)  # what we sent, CRC on or off
                except ProtocolError:
                    continue
                if not isinstance(message, Response):
                    pending, answer = message, None
        else:
            for message in reader.feed(data):
                assert isinstance(message, Response)
                if message.type is MessageType.None_ or \
                        message.result == Result.Error_FaultPinTriggered:
                    continue  # unsolicited: not an answer
                if pending is None:
                    continue
                if verdicts:
                    answer = message
                else:
                    out.append(ReplayedExchange(stamp, pending, message))
                    pending = None
    return out


def check(path: Path) -> int:
    """The number of exchanges path replays; ReplayError if it cannot be replayed."""
    count = sum(item.answer is not None for item in derive(_read(path).wire))
    if not count:
        raise ReplayError("no request in it drew an answer")
    return count


class Observer(Protocol):
    """What the player feeds: the controller's link-observer entry point and its restarts."""

    bus: EventBus

    def on_exchange(self, request: Request, answer: Response | None, stamp: float,
                    source: str | None = None) -> None:
        """One exchange, as if the link had just made it (source: whose command it was)."""

    def start_over(self, config: AcceptedConfig, after_link_up: bool) -> None:
        """The recording plays from its start: its first configuration, a fresh estimate."""

    def restore_origin(self, origin: OdometryOrigin) -> None:
        """Continue the host estimate from a recorded state."""

    def publish_latest_odometry(self) -> None:
        """Tell the outputs the latest odometry again."""


class Player:
    """Plays exchanges to an observer on its own thread: play, pause, seek, speed.

    The host estimate is re-derived: every recorded `OdometryOrigin` is restored just after
    the last exchange it had taken in, and a seek replays (silently, the bus muted) every
    exchange from the start up to the new playhead, so what the outputs show there is what
    a play from the start shows."""

    def __init__(self, path: Path, observer: Observer, *, speed: float = 1.0,
                 tracker: ModeTracker | None = None,
                 on_state: Callable[[], None] | None = None) -> None:
        self.path = path
        self._tracker = tracker
        """The replaying link's mode inference, fed like the live link feeds it."""
        self._on_state = on_state
        recording = _read(path)
        self.recorded = recording.odometry
        wire = recording.wire
        self.items = [_with_source(item, recording.sources) for item in derive(wire)]
        if not any(item.answer is not None for item in self.items):
            raise ReplayError("no request in it drew an answer")
        self._observer = observer
        self._config = recording.config
        self._origins = recording.origins
        self._times = [item.stamp for item in self.items]
        self._recorded_times = [stamp for stamp, _ in self.recorded]
        self.start = min(wire[0][0], self._times[0])
        self.duration = max(wire[-1][0], self._times[-1]) - self.start
        self.speed = speed
        self.playing = True
        self._index = 0
        self._seek: int | None = 0
        """Where the thread must (silently) play up to before going on; None: nowhere."""
        self._next_origin = 0
        self._anchor = (time.monotonic(), self.start)
        self._cond = threading.Condition()
        self._stopping = False
        self._thread = threading.Thread(target=self._run, name="p3dx-replay", daemon=True)

    def begin(self) -> None:
        """Start the playback thread (playing from the start)."""
        self._thread.start()

    def close(self) -> None:
        """Stop the thread and wait for it."""
        with self._cond:
            self._stopping = True
            self._cond.notify_all()
        if self._thread.is_alive():
            self._thread.join(5.0)

    @property
    def position(self) -> float:
        """s from the recording's start to the playhead."""
        with self._cond:
            return self._position()

    def _position(self) -> float:
        wall, recorded = self._anchor
        if self.playing:
            recorded += (time.monotonic() - wall) * self.speed
        return min(max(recorded - self.start, 0.0), self.duration)

    def control(self, *, playing: bool | None = None, speed: float | None = None,
                position: float | None = None) -> None:
        """Change any of play/pause, speed (×) and the playhead (s from start)."""
        with self._cond:
            here = self.start + self._position()
            if position is not None:
                here = self.start + min(max(position, 0.0), self.duration)
                self._index = self._seek = bisect.bisect_left(self._times, here)
            if speed is not None:
                self.speed = speed
            if playing is not None:
                self.playing = playing
            self._anchor = (time.monotonic(), here)
            self._cond.notify_all()

    def status(self) -> dict[str, Any]:
        """What `GET /api/replay` answers; `recorded` is the recorded odometry at the playhead."""
        with self._cond:
            position = self._position()
            i = bisect.bisect_right(self._recorded_times, self.start + position)
            return {"file": self.path.name, "playing": self.playing, "speed": self.speed,
                    "position": position, "duration": self.duration,
                    "exchanges": len(self.items), "played": self._index,
                    "recorded": self.recorded[i - 1][1] if i > 0 else None}

    def _restart(self) -> None:
        """Back to the recording's start: its configuration, mode and a fresh estimate."""
        first = self.recorded[0][1] if self.recorded else {}
        self._observer.start_over(self._config, first.get("delta_ms", 0) is None)
        self._next_origin = 0
        tracker = self._tracker
        if tracker is not None:
            tracker.reset()
            if self._origins:
                tracker.mode = RobotMode(self._origins[0][1].mode)

    def _emit(self, item: ReplayedExchange) -> None:
        origins = self._origins
        while self._next_origin < len(origins) and origins[self._next_origin][0] < item.stamp:
            self._observer.restore_origin(origins[self._next_origin][1])
            self._next_origin += 1
        self._observer.on_exchange(item.request, item.answer, item.stamp, item.source)
        tracker = self._tracker
        if tracker is not None:
            before = tracker.mode
            tracker.observe(item.request.type, item.answer)
            if tracker.mode is not before and self._on_state is not None:
                self._on_state()

    def _play_up_to(self, target: int) -> None:
        """Replay items[:target] from the start with the bus muted, then tell the outputs
        the odometry there once (the player's lock is not held meanwhile)."""
        bus = self._observer.bus
        bus.muted = True
        try:
            self._restart()
            for item in self.items[:target]:
                self._emit(item)
        finally:
            bus.muted = False
        self._observer.publish_latest_odometry()
        if self._on_state is not None:
            self._on_state()

    def _run(self) -> None:
        with self._cond:
            while not self._stopping:
                if self._seek is not None:
                    target, self._seek = self._seek, None
                    self._cond.release()
                    try:
                        self._play_up_to(target)
                    finally:
                        self._cond.acquire()
                    continue
                if not self.playing or self._index >= len(self.items):
                    if self._index >= len(self.items) and self.playing:
                        self._anchor, self.playing = (time.monotonic(),
                                                      self.start + self.duration), False
                    self._cond.wait(0.2)
                    continue
                item = self.items[self._index]
                wall, recorded = self._anchor
                due = wall + (item.stamp - recorded) / self.speed
                delay = due - time.monotonic()
                if delay > 0:
                    self._cond.wait(min(delay, 0.2))
                    continue
                self._index += 1
                self._emit(item)
