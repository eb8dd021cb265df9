"""Replay: the exchanges of a recording re-derived from its raw frames, played back in time.

`exchanges(path)` walks `/wire` in file order: each tx frame is decoded as the request in
flight, each rx chunk is fed to the current `FrameReader`, and an answer that is not an
unsolicited frame (fault pin, UART error) pairs with the request before it. The `Player`
hands each pair to the controller's `on_exchange` at the recorded pace, so odometry, the
command and the accepted configuration come out of today's decoder and reckoner.
"""

from __future__ import annotations

import bisect
import json
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, Protocol

from mcap.exceptions import McapError
from mcap.reader import make_reader

from protocol import (
    FRAME_SIZE,
    FrameReader,
    MessageType,
    ProtocolError,
    Request,
    Response,
    Result,
    decode,
)

from ..mode import ModeTracker
from .channels import EXCHANGE, ODOMETRY, WIRE


class ReplayError(Exception):
    """The file cannot be replayed (not MCAP, empty, truncated, no wire frames)."""


@dataclass(frozen=True, slots=True)
class ReplayedExchange:
    """One request and its answer, stamped with the answer's recorded wall-clock time."""

    stamp: float
    request: Request
    answer: Response | None
    """None: no answer came before the next request went out (a timeout)."""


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


def _read(path: Path) -> tuple[list[tuple[float, dict[str, Any]]], Wire]:
    """(recorded odometry, wire records) of a complete file; ReplayError otherwise."""
    try:
        with path.open("rb") as stream:
            _check_ends(stream)
            reader = make_reader(stream)
            summary = reader.get_summary()
            if summary is None:
                raise ReplayError(f"it has no summary; {RECOVER}")
            odometry: list[tuple[float, dict[str, Any]]] = []
            wire: Wire = []
            for _schema, channel, message in reader.iter_messages(
                    topics=[WIRE, EXCHANGE, ODOMETRY], log_time_order=False):
                stamp = message.log_time / 1e9
                if channel.topic == WIRE:
                    frame = json.loads(message.data)
                    wire.append((stamp, frame["direction"], bytes.fromhex(frame["data"])))
                elif channel.topic == EXCHANGE:
                    answered = json.loads(message.data)["answered"]
                    wire.append((stamp, "verdict", b"1" if answered else b"0"))
                else:
                    odometry.append((stamp, json.loads(message.data)))
    except OSError as exc:
        raise ReplayError(exc.strerror or str(exc)) from exc
    except (McapError, ValueError, KeyError, EOFError, AssertionError, struct.error) as exc:
        raise ReplayError(f"not a readable MCAP recording ({exc.__class__.__name__}: {exc})"
                          ) from exc
    if not any(direction != "verdict" for _, direction, _ in wire):
        raise ReplayError("it holds no wire frames (/wire)")
    return odometry, wire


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
    _odometry, wire = _read(path)
    count = sum(item.answer is not None for item in derive(wire))
    if not count:
        raise ReplayError("no request in it drew an answer")
    return count


class Observer(Protocol):
    """What the player feeds: the controller's link-observer entry point."""

    def on_exchange(self, request: Request, answer: Response | None, stamp: float) -> None:
        """One exchange, as if the link had just made it."""


class Player:
    """Plays exchanges to an observer on its own thread: play, pause, seek, speed."""

    def __init__(self, path: Path, observer: Observer, *, speed: float = 1.0,
                 tracker: ModeTracker | None = None,
                 on_state: Callable[[], None] | None = None,
                 on_restart: Callable[[bool], None] | None = None) -> None:
        self.path = path
        self._on_restart = on_restart
        """Told, before the first exchange is played again, whether the recording's first
        status followed a link-up (its interval then counts from the board's reset)."""
        self._tracker = tracker
        """The replaying link's mode inference, fed like the live link feeds it."""
        self._on_state = on_state
        self.recorded, wire = _read(path)
        self.items = derive(wire)
        if not any(item.answer is not None for item in self.items):
            raise ReplayError("no request in it drew an answer")
        self._observer = observer
        self._times = [item.stamp for item in self.items]
        self._recorded_times = [stamp for stamp, _ in self.recorded]
        self.start = min(wire[0][0], self._times[0])
        self.duration = max(wire[-1][0], self._times[-1]) - self.start
        self.speed = speed
        self.playing = True
        self._index = 0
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
                self._index = bisect.bisect_left(self._times, here)
                if self._index > 0:  # show where the robot was at once
                    self._emit(self.items[self._index - 1])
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

    def _emit(self, item: ReplayedExchange) -> None:
        self._observer.on_exchange(item.request, item.answer, item.stamp)
        tracker = self._tracker
        if tracker is not None:
            before = tracker.mode
            tracker.observe(item.request.type, item.answer)
            if tracker.mode is not before and self._on_state is not None:
                self._on_state()

    def _run(self) -> None:
        with self._cond:
            while not self._stopping:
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
                if self._index == 0 and self._on_restart is not None:
                    first = self.recorded[0][1] if self.recorded else {}
                    self._on_restart(first.get("delta_ms", 0) is None)
                self._index += 1
                self._emit(item)
