"""`LinkQueue`: what the link thread sends next, in priority order (thread-safe).

Emergency requests first; then mode and config requests (and actions such as the demo's
power cycle); then the latest velocity (one slot, newer replaces older); then the poll when
it is due. Nothing goes out while paused. Every queued request resolves its futures: with the
board's answer, or with `LinkClosed` if it is dropped (link down, stopping, not in Run).
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import Any

from p3dx_web.core.types import Twist
from p3dx_web.link.wire import LinkClosed, LinkError
from protocol import Request, Response, RunSetVelocity


@dataclass
class Job:
    """One request (or an action run on the link thread) and the futures waiting for it."""

    request: Request
    futures: list[Future[Any]] = field(default_factory=list)
    action: Callable[[], Any] | None = None
    """Run on the link thread instead of sending request; its result goes to the futures."""
    relearn: bool = True
    """After the action, the mode is learnt afresh (the board may have been reset)."""


def fail(job: Job, exc: LinkError) -> None:
    """Resolve every future of job that is still waiting with exc."""
    for future in job.futures:
        if not future.done():
            future.set_exception(exc)


class LinkQueue:
    """The urgent and normal request queues, the velocity slot and the poll clock."""

    def __init__(self, period: float) -> None:
        self.period = period
        self.cond = threading.Condition()
        self._urgent: deque[Job] = deque()
        self._requests: deque[Job] = deque()
        self._velocity: Job | None = None
        self.next_poll = 0.0
        self.paused = False
        self.stopping = False
        self.accepting = False
        """False while the link is down or stopping: new requests fail at once."""
        self.epoch = 0
        """How many times the queue was closed (the link went down)."""

    def put(self, job: Job, *, urgent: bool, why_not: str) -> None:
        """Queue job (urgent: ahead of everything), or fail it with why_not if not accepting."""
        with self.cond:
            if not self.accepting or self.stopping:
                fail(job, LinkClosed(why_not))
                return
            (self._urgent if urgent else self._requests).append(job)
            self.cond.notify_all()

    def put_velocity(self, twist: Twist, why_not: str,
                     epoch: int | None = None) -> Future[Response]:
        """Put twist in the velocity slot (replacing an unsent one, whose futures it takes);
        refused if the link went down since `epoch` (a command decided before a reconnect)."""
        future: Future[Response] = Future()
        with self.cond:
            if not self.accepting or self.stopping or epoch not in (None, self.epoch):
                future.set_exception(LinkClosed(why_not))
                return future
            old = self._velocity.futures if self._velocity else []
            self._velocity = Job(RunSetVelocity(twist.linear, twist.angular), [*old, future])
            self.cond.notify_all()
        return future

    def urgent_waiting(self) -> bool:
        """Whether an urgent request waits (a poll or a velocity is not sent again before it)."""
        return bool(self._urgent)

    def drop_velocity(self, why: str) -> None:
        """Forget an unsent velocity: it must never go out late."""
        with self.cond:
            job, self._velocity = self._velocity, None
        if job is not None:
            fail(job, LinkClosed(why))

    def pause(self, paused: bool) -> None:
        """Hold (or resume) all traffic."""
        with self.cond:
            self.paused = paused
            self.cond.notify_all()

    def stop(self) -> None:
        """Make `next_job` return None and refuse new requests."""
        with self.cond:
            self.stopping = True
            self.cond.notify_all()

    def wait(self, seconds: float) -> None:
        """Sleep up to seconds, waking early on stop."""
        with self.cond:
            if not self.stopping:
                self.cond.wait(seconds)

    def close(self, exc: LinkError) -> None:
        """Stop accepting and fail everything queued with exc."""
        with self.cond:
            self.accepting = False
            self.epoch += 1
            jobs = [*self._urgent, *self._requests, *([self._velocity] if self._velocity else [])]
            self._urgent.clear()
            self._requests.clear()
            self._velocity = None
        for job in jobs:
            fail(job, exc)

    def next_job(self, velocity_allowed: Callable[[], bool],
                 poll: Callable[[float], Job]) -> Job | None:
        """Block until something is due; None once stopping."""
        with self.cond:
            while not self.stopping:
                if self.paused:
                    self.cond.wait(0.1)
                    continue
                if self._urgent:
                    return self._urgent.popleft()
                if self._requests:
                    return self._requests.popleft()
                if self._velocity is not None:
                    job, self._velocity = self._velocity, None
                    if not velocity_allowed():
                        fail(job, LinkClosed("dropped: e-stop latched or not in Run"))
                        continue
                    return job
                now = time.monotonic()
                if now >= self.next_poll:
                    behind = now - self.next_poll > self.period
                    self.next_poll = (now if behind else self.next_poll) + self.period
                    return poll(now)
                self.cond.wait(self.next_poll - now)
        return None
