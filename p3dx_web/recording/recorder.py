"""`Recorder`: an event-bus listener that hands events to its own writer thread.

`on_event` only appends to a bounded queue (a full queue drops and counts), so a slow disk
never slows the link. The thread turns events into MCAP messages, adds the link counters
once a second and, in demo, the ground truth, and flushes once a second. A write error
(disk full) ends the recording: the file is closed as it is and `on_stopped(reason)` runs.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable
from typing import Any

from p3dx_web.core.events import Odometry
from p3dx_web.recording.channels import RECORDED_EVENTS, counters_record, records_of, truth_record
from p3dx_web.recording.writer import RotatingWriter

QUEUE_SIZE = 8192
"""events: ~30 s of a 50 Hz link's events before anything is dropped."""
FLUSH_PERIOD = 1.0
"""s between flushes: a SIGKILL loses at most this plus one chunk being built."""
COUNTERS_PERIOD = 1.0
TRUTH_PERIOD = 0.1
BATCH_PERIOD = 0.05
"""s between wake-ups: the thread drains its queue in batches, not once per event (at 50 Hz
that is 20 wake-ups a second instead of about 250, each a context switch and a GIL hand-off
landing right after the exchange that made the event)."""
log = logging.getLogger(__name__)

Counters = Callable[[], dict[str, Any]]
Truth = Callable[[], tuple[float, float, float] | None]


class Recorder:
    """Listener: `accepts` the recorded event kinds; `stop()` finishes the file off the loop."""

    accepts: tuple[type, ...] = RECORDED_EVENTS

    def __init__(self, writer: RotatingWriter, *, counters: Counters | None = None,
                 truth: Truth | None = None,
                 on_stopped: Callable[[str | None], None] | None = None,
                 queue_size: int = QUEUE_SIZE) -> None:
        self.writer = writer
        self._counters = counters
        self._truth = truth
        self._on_stopped = on_stopped
        self._queue: queue.Queue[object] = queue.Queue(queue_size)
        self._stopping = threading.Event()
        self.dropped = 0
        self.error: str | None = None
        self.started = time.time()
        self._thread = threading.Thread(target=self._run, name="p3dx-recorder", daemon=True)

    def start(self) -> None:
        """Start the writer thread."""
        self._thread.start()

    def on_event(self, event: object) -> None:
        """Queue event for the thread (never blocks; drops and counts when full). A held
        pose is not recorded: it adds nothing to the file, and a replay re-derives the
        odometry from the exchanges alone."""
        if self._stopping.is_set() or (isinstance(event, Odometry) and event.held):
            return
        try:
            self._queue.put_nowait(event)
        except queue.Full:
            self.dropped += 1

    def stop(self) -> None:
        """Ask the thread to write what is queued, finish the file and end (does not wait)."""
        self._stopping.set()

    def join(self, timeout: float | None = None) -> bool:
        """Wait for the thread to end; True if it has."""
        if self._thread.is_alive():
            self._thread.join(timeout)
        return not self._thread.is_alive()

    @property
    def running(self) -> bool:
        """The thread is writing (not stopped, not failed)."""
        return self._thread.is_alive() and not self._stopping.is_set()

    def _run(self) -> None:
        reason: str | None = None
        try:
            self._loop()
            self.writer.finish()
        except Exception as exc:  # a disk error must end the recording, never the server
            reason = f"recording stopped: {exc.__class__.__name__}: {exc}"
            self.error = reason
            log.warning("%s", reason)
            self.writer.abandon()
        self._stopping.set()
        if self._on_stopped is not None:
            self._on_stopped(reason)

    def _drain(self) -> None:
        """Write every queued event. Between events the GIL goes to whoever waits for it:
        a backlog would otherwise keep this thread running until CPython's switch interval
        (5 ms by default) forces a switch, while the link thread waits with a command."""
        while True:
            try:
                event = self._queue.get_nowait()
            except queue.Empty:
                return
            for record in records_of(event):
                self.writer.write(record)
            time.sleep(0)

    def _loop(self) -> None:
        now = time.time()
        next_flush = now + FLUSH_PERIOD
        next_counters = now
        next_truth = now
        while True:
            stopping = self._stopping.wait(BATCH_PERIOD)
            self._drain()
            now = time.time()
            if self._counters is not None and now >= next_counters:
                next_counters = now + COUNTERS_PERIOD
                counters = dict(self._counters(), recorder_dropped=self.dropped)
                self.writer.write(counters_record(now, counters))
            if self._truth is not None and now >= next_truth:
                next_truth = now + TRUTH_PERIOD
                pose = self._truth()
                if pose is not None:
                    self.writer.write(truth_record(now, *pose))
            if stopping:
                return
            if now >= next_flush:
                next_flush = now + FLUSH_PERIOD
                self.writer.flush()
