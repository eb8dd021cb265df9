"""`RobotLink`: the one thread that owns the serial port, one request in flight at a time.

Errors (in `wire.py`): `LinkError` → `LinkClosed` (port down, 503), `LinkTimeout` (504).

What goes out next, in order: emergency requests; mode and config requests; the latest
velocity (one slot, newer replaces older); the poll at `poll_hz` (Run_SetVelocity from the
velocity provider while it has something to send in Run, Run_GetStatus otherwise, the zero
probe while the mode is unknown). Mode follow-ups (see `mode.py`) go out right after the
answer that calls for them, before anything else. Timeouts, late bytes, UART-error retries
and realigning the board's 41-byte window are `wire.FramedPort`'s job. If the port fails, pending
requests fail with `LinkClosed` and the port is reopened with backoff; on the way back up the
link learns the mode by probing, zero first (and Emergency_Begin first if the e-stop is latched).
The same re-learning follows a stall (the board fell silent, then spoke again: it may have reset).
Unsolicited frames (fault pin, UART errors) become `LinkEvent`s. Everything the link sees is
told to one `LinkObserver` (the controller), which turns it into events for the outputs.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import Protocol

import serial

from protocol import (
    DEFAULT_LED,
    ConfigLed,
    EmergencyBegin,
    Request,
    Response,
    Result,
    RunGetStatus,
    RunSetVelocity,
)

from .command import Twist
from .mode import Followup, ModeTracker, RobotMode
from .wire import FramedPort, LinkClosed, LinkError, LinkEvent, LinkStats, LinkTimeout

__all__ = ["LinkClosed", "LinkError", "LinkEvent", "LinkStats", "LinkTimeout", "RobotLink"]

RECENT_EVENTS = 20


@dataclass
class _Job:
    request: Request
    futures: list[Future[Response]] = field(default_factory=list)
    retries: int = 0


VelocityProvider = Callable[[float], Twist | None]


class LinkObserver(Protocol):
    """What the link tells its owner, from the link thread (each call must be quick)."""

    def on_exchange(self, request: Request, answer: Response | None, stamp: float) -> None:
        """request went out; answer is None when none came (timeout); stamp is Unix time."""

    def on_state(self) -> None:
        """Connected, ready or the inferred mode changed."""

    def on_unsolicited(self, event: LinkEvent) -> None:
        """The board sent a frame nobody asked for (fault pin, UART error)."""

    def on_wire(self, direction: str, data: bytes) -> None:
        """Bytes written ("tx") or read ("rx") on the port, as they were."""


class RobotLink:
    """Owns the port on its own thread; submit requests from anywhere, get `Future`s back."""

    def __init__(
        self,
        url: str,
        *,
        baudrate: int = 115200,
        poll_hz: float = 50.0,
        crc: bool = True,
        transaction_timeout: float = 0.05,
        profile: list[Request] | None = None,
    ) -> None:
        self.url = url
        self._baudrate = baudrate
        self._period = 1.0 / poll_hz
        self._crc = crc
        self._timeout = transaction_timeout
        self.profile = list(profile or [])
        self.stats = LinkStats()
        self.tracker = ModeTracker()
        self.connected = False
        self.ready = False
        """True once the link-up sequence (e-stop, zero probe, profile) has run."""
        self.estop_latched = False
        self.probe_led = DEFAULT_LED
        self._wire: FramedPort | None = None
        self._cond = threading.Condition()
        self._urgent: deque[_Job] = deque()
        self._requests: deque[_Job] = deque()
        self._velocity: _Job | None = None
        self._next_poll = 0.0
        self._paused = False
        self._stopping = False
        self.velocity_provider: VelocityProvider | None = None
        self.velocity_unconfirmed: Callable[[], None] | None = None
        """Called when a SetVelocity drew no Ok (lost, UART error, refused): a zero that was
        meant to stop the robot must go out again, not count as sent."""
        self.observer: LinkObserver | None = None
        """Set once, before start(); told every exchange, state change and wire byte."""
        self.last_error: str | None = None
        """Why the port last failed to open or went down (the OS reason)."""
        self.events: deque[LinkEvent] = deque(maxlen=RECENT_EVENTS)
        """The most recent unsolicited frames, oldest first."""
        self._thread = threading.Thread(target=self._run, name="p3dx-link", daemon=True)

    @property
    def mode(self) -> RobotMode:
        """The firmware's mode as inferred so far."""
        return self.tracker.mode

    def start(self) -> None:
        """Start the link thread (it opens the port and keeps it open)."""
        self._thread.start()

    def close(self) -> None:
        """Command zero if in Run, close the port, end the thread."""
        with self._cond:
            self._stopping = True
            self._cond.notify_all()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)

    def drop_velocity(self) -> None:
        """Forget an unsent velocity (e-stop, mode change): it must never go out late."""
        with self._cond:
            job, self._velocity = self._velocity, None
        if job is not None:
            _fail(job, LinkClosed("dropped: e-stop latched or mode changed"))

    def pause(self, paused: bool = True) -> None:
        """Hold (or resume) all traffic: nothing is sent while paused, not even polls."""
        with self._cond:
            self._paused = paused
            self._cond.notify_all()

    def submit(self, request: Request, *, urgent: bool = False) -> Future[Response]:
        """Queue request (urgent: ahead of everything); the future gets the board's answer."""
        job = _Job(request, [Future()])
        with self._cond:
            if not self.connected or self._stopping:
                job.futures[0].set_exception(LinkClosed(f"serial link {self.url} is down"))
                return job.futures[0]
            (self._urgent if urgent else self._requests).append(job)
            self._cond.notify_all()
        return job.futures[0]

    def set_velocity(self, twist: Twist) -> Future[Response]:
        """Put twist in the velocity slot (replacing an unsent one); it goes out next free slot."""
        future: Future[Response] = Future()
        with self._cond:
            if not self.connected or self._stopping:
                future.set_exception(LinkClosed(f"serial link {self.url} is down"))
                return future
            old = self._velocity.futures if self._velocity else []
            self._velocity = _Job(RunSetVelocity(twist.linear, twist.angular), [*old, future])
            self._cond.notify_all()
        return future

    # ---- the link thread ----

    def _run(self) -> None:
        backoff = 0.05
        while not self._stopping:
            if self._wire is None:
                if not self._open():
                    self.stats.open_failures += 1
                    with self._cond:
                        self._cond.wait(backoff)
                    backoff = min(backoff * 2.0, 1.0)
                    continue
                backoff = 0.05
            try:
                if not self.connected:
                    self._link_up()
                job = self._next_job()
                if job is not None:
                    stalled = self.stats.stalled
                    self._execute(job)
                    if self._wire is not None and self._wire.recovered:
                        self._learn_mode()
                    elif self.stats.stalled != stalled:
                        self._notify_state()
            except (serial.SerialException, OSError) as exc:
                self._link_down(exc)
        self._shutdown()

    def _open(self) -> bool:
        try:
            port = serial.serial_for_url(
                self.url, baudrate=self._baudrate, timeout=0.005, write_timeout=1.0
            )
        except (serial.SerialException, OSError, ValueError) as exc:
            self.last_error = str(exc)
            return False
        self._wire = FramedPort(port, crc=self._crc, timeout=self._timeout, stats=self.stats,
                                on_event=self._on_unsolicited, tap=self._on_wire)
        self.last_error = None
        return True

    def _link_up(self) -> None:
        with self._cond:
            self.connected = True
        self._learn_mode()

    def _learn_mode(self) -> None:
        """Forget the mode, then learn it again: e-stop if latched, zero first, probe, profile."""
        if self._wire is not None:
            self._wire.recovered = False
        self.tracker.reset()
        self._notify_state()
        if self.estop_latched:
            self._execute(_Job(EmergencyBegin()))
        self._execute(_Job(RunSetVelocity(0.0, 0.0)))
        self.ready = True
        self._next_poll = time.monotonic() + self._period

    def _link_down(self, exc: BaseException) -> None:
        self.last_error = str(exc)
        wire, self._wire = self._wire, None
        if wire is not None:
            wire.close()
        with self._cond:
            was_connected = self.connected
            self.connected = self.ready = False
            jobs = [*self._urgent, *self._requests]
            if self._velocity:
                jobs.append(self._velocity)
            self._urgent.clear()
            self._requests.clear()
            self._velocity = None
        for job in jobs:
            _fail(job, LinkClosed(f"serial link {self.url} went down: {exc}"))
        self.tracker.reset()
        if was_connected:
            self.stats.reconnects += 1
            self._notify_state()

    def _shutdown(self) -> None:
        with self._cond:
            jobs = [*self._urgent, *self._requests, *([self._velocity] if self._velocity else [])]
            self._urgent.clear()
            self._requests.clear()
            self._velocity = None
        for job in jobs:
            _fail(job, LinkClosed("the server is stopping"))
        if self._wire is not None:
            if self.connected and self.mode in (RobotMode.RUN, RobotMode.UNKNOWN):
                with contextlib.suppress(serial.SerialException, OSError):
                    self._transact(RunSetVelocity(0.0, 0.0))
            self._wire.close()
            self._wire = None
        self.connected = False

    def _next_job(self) -> _Job | None:
        with self._cond:
            while not self._stopping:
                if not self._paused:
                    if self._urgent:
                        return self._urgent.popleft()
                    if self._requests:
                        return self._requests.popleft()
                    if self._velocity is not None:
                        job, self._velocity = self._velocity, None
                        if self.estop_latched or self.tracker.mode is not RobotMode.RUN:
                            _fail(job, LinkClosed("dropped: e-stop latched or not in Run"))
                            continue
                        return job
                    now = time.monotonic()
                    if now >= self._next_poll:
                        behind = now - self._next_poll > self._period
                        self._next_poll = (now if behind else self._next_poll) + self._period
                        return self._poll_job(now)
                    self._cond.wait(self._next_poll - now)
                else:
                    self._cond.wait(0.1)
        return None

    def _poll_job(self, now: float) -> _Job:
        mode = self.tracker.mode
        if mode is RobotMode.UNKNOWN:
            return _Job(RunSetVelocity(0.0, 0.0))
        if mode is RobotMode.RUN and self.velocity_provider is not None:
            twist = self.velocity_provider(now)
            if twist is not None:
                return _Job(RunSetVelocity(twist.linear, twist.angular))
        return _Job(RunGetStatus())

    def _execute(self, job: _Job) -> None:
        """Send job's request (retrying an emergency once), run follow-ups, resolve futures."""
        try:
            answer = self._transact(job.request)
            while answer is None and isinstance(job.request, EmergencyBegin) and job.retries < 2:
                job.retries += 1
                answer = self._transact(job.request)
        except BaseException as exc:
            _fail(job, LinkClosed(f"serial link {self.url} went down: {exc}"))
            raise
        mode_before = self.tracker.mode
        followup = self.tracker.observe(job.request.type, answer)
        self._run_followups(followup)
        if self.tracker.mode is not mode_before:
            self._notify_state()
        for future in job.futures:
            if future.done():
                continue
            if answer is None:
                future.set_exception(LinkTimeout(f"no answer to {job.request.type.name}"))
            else:
                future.set_result(answer)

    def _run_followups(self, followup: Followup) -> None:
        for _ in range(8):  # a probe chain is at most zero → LED → profile
            if followup is Followup.NONE:
                return
            if followup is Followup.APPLY_PROFILE:
                for request in self.profile:
                    self.tracker.observe(request.type, self._transact(request))
                return
            probe: Request = (
                RunSetVelocity(0.0, 0.0) if followup is Followup.ZERO_VELOCITY else self.probe_led
            )
            followup = self.tracker.observe(probe.type, self._transact(probe))

    def _transact(self, request: Request) -> Response | None:
        """One request → one answer through the port (None after a timeout)."""
        assert self._wire is not None
        answer = self._wire.transact(request)
        unconfirmed = answer is None or answer.result != Result.Ok
        if unconfirmed and isinstance(request, RunSetVelocity) and self.velocity_unconfirmed:
            self.velocity_unconfirmed()
        if answer is not None and isinstance(request, ConfigLed) and answer.result == Result.Ok:
            self.probe_led = request
        if self.observer is not None:
            self.observer.on_exchange(request, answer, time.time())
        return answer

    def _notify_state(self) -> None:
        if self.observer is not None:
            self.observer.on_state()

    def _on_unsolicited(self, frame: Response) -> None:
        event = LinkEvent.of(frame, time.time())
        self.events.append(event)
        if self.observer is not None:
            self.observer.on_unsolicited(event)

    def _on_wire(self, direction: str, data: bytes) -> None:
        if self.observer is not None:
            self.observer.on_wire(direction, data)


def _fail(job: _Job, exc: LinkError) -> None:
    for future in job.futures:
        if not future.done():
            future.set_exception(exc)
