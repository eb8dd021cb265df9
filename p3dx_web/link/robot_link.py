"""`RobotLink`: the one thread that owns the serial port, one request in flight at a time.

Errors (in `wire.py`): `LinkError` → `LinkClosed` (port down, 503), `LinkTimeout` (504).

What goes out next is `link_queue.LinkQueue`'s order (emergency, mode/config, latest velocity,
poll). What an answer means, and what must go out right after it, is not the link's to
decide: it tells every exchange and event to its injected `Supervisor` (`supervisor.py`; the
safety model implements it), which sends the follow-ups through the link's `transact` and
says whether the velocity slot may go out and what to poll with outside Run. Timeouts,
UART-error retries and realigning the board's window are `wire.FramedPort`'s job. If the port
fails, pending requests fail with `LinkClosed` and the port is reopened with backoff; on the
way back up the supervisor says what to send first (the e-stop if latched, the zero probe).
The same re-learning follows a stall (the board may have reset) and a `run_on_link` action.
Everything the link sees is told to one `LinkObserver` (the controller), which turns it into
events for the outputs.
"""

from __future__ import annotations

import contextlib
import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import Future
from typing import Any, Protocol

import serial

from p3dx_web.core.logs import RepeatLimiter, os_reason
from p3dx_web.core.types import RobotMode, Twist
from p3dx_web.link import ports
from p3dx_web.link.queue import Job, LinkQueue, fail
from p3dx_web.link.supervisor import RequestVetoed, Supervisor, send_retrying
from p3dx_web.link.wire import FramedPort, LinkClosed, LinkError, LinkEvent, LinkStats, LinkTimeout
from protocol import (
    Request,
    Response,
    Result,
    RunGetStatus,
    RunSetVelocity,
)

__all__ = ["LinkClosed", "LinkError", "LinkEvent", "LinkStats", "LinkTimeout", "RobotLink"]

RECENT_EVENTS = 20
log = logging.getLogger(__name__)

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
        supervisor: Supervisor,
        *,
        baudrate: int = 115200,
        poll_hz: float = 50.0,
        crc: bool = True,
        transaction_timeout: float = 0.05,
    ) -> None:
        self.url = url
        self._baudrate = baudrate
        self._crc = crc
        self._timeout = transaction_timeout
        self.stats = LinkStats()
        self.supervisor = supervisor
        """What the answers mean and what follows them (the safety model)."""
        self.connected = False
        self.ready = False
        """True once the link-up sequence (e-stop, zero probe, profile) has run."""
        self._wire: FramedPort | None = None
        self._queue = LinkQueue(1.0 / poll_hz)
        self._repeats = RepeatLimiter(log)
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
        return self.supervisor.mode

    def start(self) -> None:
        """Start the link thread (it opens the port and keeps it open)."""
        self._thread.start()

    def close(self) -> None:
        """Command zero if in Run, close the port, end the thread."""
        self._queue.stop()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)

    def drop_velocity(self) -> None:
        """Forget an unsent velocity (e-stop, mode change): it must never go out late."""
        self._queue.drop_velocity("dropped: e-stop latched or mode changed")

    def pause(self, paused: bool = True) -> None:
        """Hold (or resume) all traffic: nothing is sent while paused, not even polls."""
        self._queue.pause(paused)

    def submit(self, request: Request, *, urgent: bool = False) -> Future[Response]:
        """Queue request (urgent: ahead of everything); the future gets the board's answer."""
        job = Job(request, [Future()])
        self._queue.put(job, urgent=urgent, why_not=f"serial link {self.url} is down")
        return job.futures[0]

    def run_on_link(self, action: Callable[[], Any], *, relearn: bool = True) -> Future[Any]:
        """Run action on the link thread between requests, then (relearn) learn the mode
        afresh (the demo's power cycle: nothing may go out while the board is being reset)."""
        job = Job(RunGetStatus(), [Future()], action=action, relearn=relearn)
        self._queue.put(job, urgent=True, why_not=f"serial link {self.url} is down")
        return job.futures[0]

    def set_velocity(self, twist: Twist, epoch: int | None = None) -> Future[Response]:
        """Put twist in the velocity slot (replacing an unsent one); it goes out next free slot
        (refused if the link went down since epoch)."""
        return self._queue.put_velocity(twist, f"serial link {self.url} is down", epoch)

    @property
    def epoch(self) -> int:
        """Changes whenever the link goes down: a command decided before must not go out."""
        return self._queue.epoch

    # ---- the link thread ----

    def _run(self) -> None:
        backoff = 0.05
        while not self._queue.stopping:
            if self._wire is None:
                if not self._open():
                    self.stats.open_failures += 1
                    self._queue.wait(backoff)
                    backoff = min(backoff * 2.0, 1.0)
                    continue
                backoff = 0.05
            try:
                if not self.connected:
                    self._link_up()
                job = self._queue.next_job(self._velocity_allowed, self._poll_job)
                if job is None:
                    continue
                if job.action is not None:
                    self._run_action(job)
                    continue
                stalled = self.stats.stalled
                self._execute(job)
                if self._wire is not None and self._wire.recovered:
                    log.info("the board answers again after a stall; re-learning its mode")
                    self._learn_mode()
                elif self.stats.stalled != stalled:
                    log.warning("the board on %s stopped answering (stalled)", self.url)
                    self._notify_state()
            except (serial.SerialException, OSError) as exc:
                self._link_down(exc)
        self._shutdown()

    def _open(self) -> bool:
        try:
            port, early = ports.open_counting(  # exclusively: one program owns the port
                self.url, baudrate=self._baudrate, timeout=0.005, write_timeout=1.0
            )
        except (serial.SerialException, OSError, ValueError) as exc:
            self.last_error = os_reason(exc)
            self._repeats.log(logging.WARNING, "open", "cannot open %s: %s (retrying)",
                              self.url, os_reason(exc))
            return False
        self._repeats.forget("open")
        if early:  # bytes before our first frame: not ours (a prober?)
            self.stats.early_bytes += early
            log.warning("%d bytes were waiting on %s before the server's first frame: another "
                        "program (ModemManager?) talked to the board; see the udev rule "
                        "(`p3dx-web udev-rule`)", early, self.url)
        self._wire = FramedPort(port, crc=self._crc, timeout=self._timeout, stats=self.stats,
                                on_event=self._on_unsolicited, tap=self._on_wire)
        # a poll or a non-zero velocity that drew a UART error is not sent again while urgent
        # work waits or anything blocks driving (an e-stop latched before it is queued)
        self._wire.preempt = lambda: (self._queue.urgent_waiting()
                                      or not self.supervisor.velocity_allowed())
        self._wire.on_answering = self._on_answering
        self.last_error = None
        return True

    def _link_up(self) -> None:
        with self._queue.cond:
            self.connected = True
            self._queue.accepting = True
        again = f" (reconnect {self.stats.reconnects})" if self.stats.reconnects else ""
        log.info("link up on %s%s", self.url, again)
        self._learn_mode()

    def _learn_mode(self, *, after_action: bool = False) -> None:
        """Forget the mode, then learn it again: what the supervisor says goes out first
        (after_action: a `run_on_link` action, a power cycle, said what the board is)."""
        if self._wire is not None:
            self._wire.recovered = False
        first = self.supervisor.relearn(after_action=after_action)
        self._notify_state()
        for request in first:
            self._execute(Job(request))
        self.supervisor.learned()
        self.ready = True
        self._queue.next_poll = time.monotonic() + self._queue.period

    def _run_action(self, job: Job) -> None:
        assert job.action is not None
        try:
            result = job.action()
        except Exception as exc:  # the action's failure is the caller's to report
            job.futures[0].set_exception(exc)
            return
        if job.relearn:
            self._learn_mode(after_action=True)
        job.futures[0].set_result(result)

    def _link_down(self, exc: BaseException) -> None:
        self.last_error = os_reason(exc)
        wire, self._wire = self._wire, None
        if wire is not None:
            wire.close()
        was_connected = self.connected
        self.connected = self.ready = False
        self._queue.close(LinkClosed(f"serial link {self.url} went down: {exc}"))
        self.supervisor.link_lost()
        if was_connected:
            log.warning("link down on %s: %s (reconnecting)", self.url, os_reason(exc))
            self.stats.reconnects += 1
            self._notify_state()

    def _shutdown(self) -> None:
        self._queue.close(LinkClosed("the server is stopping"))
        if self._wire is not None:
            if self.connected and self.mode in (RobotMode.RUN, RobotMode.UNKNOWN):
                with contextlib.suppress(serial.SerialException, OSError):
                    self._transact(RunSetVelocity(0.0, 0.0))
            self._wire.close()
            self._wire = None
        self.connected = False

    def _velocity_allowed(self) -> bool:
        return self.supervisor.velocity_allowed()

    def _poll_job(self, now: float) -> Job:
        request = self.supervisor.poll_request()
        if request is not None:
            return Job(request)
        if self.velocity_provider is not None:
            twist = self.velocity_provider(now)
            if twist is not None and (self.supervisor.velocity_allowed()
                                      or (twist.linear, twist.angular) == (0.0, 0.0)):
                return Job(RunSetVelocity(twist.linear, twist.angular))
        return Job(RunGetStatus())

    def _execute(self, job: Job) -> None:
        """Send job's request (retrying an emergency once), run follow-ups, resolve futures."""
        mode_before = self.supervisor.mode
        veto = self.supervisor.vetoes(job.request)
        if veto is not None:
            log.warning("%s not sent: %s", job.request.type.name, veto)
            fail(job, RequestVetoed(veto))
            return
        try:
            answer = send_retrying(job.request, self._transact)
        except BaseException as exc:
            fail(job, LinkClosed(f"serial link {self.url} went down: {exc}"))
            raise
        self.supervisor.after(job.request, answer, self._transact)
        mode = self.supervisor.mode
        if mode is not mode_before:
            level = logging.DEBUG if mode is RobotMode.UNKNOWN else logging.INFO
            log.log(level, "mode %s → %s (after %s)", mode_before.value, mode.value,
                    job.request.type.name)
            self._notify_state()
        for future in job.futures:
            if future.done():
                continue
            if answer is None:
                future.set_exception(LinkTimeout(f"no answer to {job.request.type.name}"))
            else:
                future.set_result(answer)

    def _transact(self, request: Request) -> Response | None:
        """One request → one answer through the port (None after a timeout)."""
        assert self._wire is not None
        answer = self._wire.transact(request)
        unconfirmed = answer is None or answer.result != Result.Ok
        if unconfirmed and isinstance(request, RunSetVelocity) and self.velocity_unconfirmed:
            self.velocity_unconfirmed()
        if self.observer is not None:
            self.observer.on_exchange(request, answer, time.time())
        return answer

    def _notify_state(self) -> None:
        if self.observer is not None:
            self.observer.on_state()

    def _on_answering(self, answering: bool) -> None:
        """The board missed an answer, or answers again: say so now (not after the stall)."""
        if not answering:
            self._repeats.log(logging.INFO, "silent", "the board on %s did not answer",
                              self.url)
        self._notify_state()

    def _on_unsolicited(self, frame: Response) -> None:
        event = LinkEvent.of(frame, time.time())
        self.events.append(event)
        self.supervisor.unsolicited()
        self._repeats.log(logging.WARNING, f"event:{event.result}",
                          "unsolicited frame from the board: %s", event.result)
        if self.observer is not None:
            self.observer.on_unsolicited(event)

    def _on_wire(self, direction: str, data: bytes) -> None:
        if self.observer is not None:
            self.observer.on_wire(direction, data)

