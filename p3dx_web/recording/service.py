"""`RecordingService`: start and stop recordings on the app's event bus; what the API shows.

While a recording runs its `Recorder` is a listener of `controller.bus`; when none runs,
nothing is registered, so the link builds no wire-frame events for it. A recorder that fails
(disk full) is removed from the bus on the loop thread and its reason kept for the API.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from p3dx_web import __version__
from p3dx_web.core.events import Event
from p3dx_web.core.schemas import config_body
from p3dx_web.recording import files
from p3dx_web.recording.channels import CONFIG, Record, json_bytes, origin_record
from p3dx_web.recording.recorder import Recorder, Truth
from p3dx_web.recording.writer import Opener, RotatingWriter, metadata_of

if TYPE_CHECKING:
    from p3dx_web.control.controller import RobotController
    from p3dx_web.core.settings import Settings

STOP_WAIT = 5.0
"""s the shutdown waits for the last file to be finished."""


@dataclass(frozen=True, slots=True)
class RecordingStopped(Event):
    """A recording ended by itself: a write error (disk full); the file is kept as it is."""

    file: str | None
    reason: str


def config_values(controller: RobotController) -> dict[str, dict[str, Any]]:
    """The accepted configuration as the API shows it, by kind."""
    config = controller.config
    return config_body(config.robot, config.pid, config.led)


class RecordingService:
    """One recording at a time into `settings.record_dir`; `status()` for the API."""

    def __init__(self, settings: Settings, controller: RobotController,
                 loop: asyncio.AbstractEventLoop, *, truth: Truth | None = None,
                 on_change: Callable[[], None] | None = None) -> None:
        self.settings = settings
        self.directory = Path(settings.record_dir)
        self.controller = controller
        self._loop = loop
        self._truth = truth
        self._on_change = on_change
        self.recorder: Recorder | None = None
        self._finishing: list[Recorder] = []
        self.last_file: str | None = None
        self.error: str | None = None
        self.opener: Opener | None = None
        """How files are opened (None: the writer's own); a test seam for a failing disk."""

    @property
    def active(self) -> bool:
        """A recording is running."""
        return self.recorder is not None

    def start(self) -> None:
        """Start recording into a new file (nothing happens if one is running)."""
        if self.recorder is not None:
            return
        controller, settings = self.controller, self.settings
        metadata = metadata_of(__version__, settings.model_dump(mode="json"),
                               controller.link.url, config_values(controller)["robot"])
        writer = RotatingWriter(self.directory, metadata=metadata,
                                max_bytes=settings.record_max_bytes,
                                max_seconds=settings.record_max_seconds,
                                quota=settings.record_quota_bytes, preamble=self._preamble)
        if self.opener is not None:
            writer.opener = self.opener
        recorder = Recorder(writer, counters=lambda: asdict(controller.link.stats),
                            truth=self._truth, on_stopped=self._stopped_from_thread)
        self.error = None
        recorder.start()
        controller.bus.add_listener(recorder)
        self.recorder = recorder
        self._changed()

    def stop(self) -> None:
        """Stop the running recording; its thread finishes the file in the background."""
        recorder, self.recorder = self.recorder, None
        if recorder is None:
            return
        self._finishing.append(recorder)
        self.controller.bus.remove_listener(recorder)  # calls recorder.stop()
        self.last_file = recorder.writer.path.name if recorder.writer.path else None
        self._changed()

    async def close(self) -> None:
        """Stop and wait (off the loop) for every file to be finished."""
        self.stop()
        for recorder in self._finishing:
            await asyncio.to_thread(recorder.join, STOP_WAIT)
        self._finishing.clear()

    def _preamble(self, stamp: float) -> list[Record]:
        """What opens every file: the accepted configuration and the host estimate's state."""
        return [*((CONFIG, stamp, json_bytes({"kind": kind, "values": values}))
                  for kind, values in config_values(self.controller).items()),
                origin_record(self.controller.origin("file_start", stamp))]

    def _stopped_from_thread(self, reason: str | None) -> None:
        if reason is not None:
            self._loop.call_soon_threadsafe(self._failed, reason)

    def _failed(self, reason: str) -> None:
        recorder = self.recorder
        if recorder is None or recorder.error != reason:
            return
        self.error = reason
        self.stop()
        self.controller.bus.publish(RecordingStopped(time.time(), self.last_file, reason))

    def _changed(self) -> None:
        if self._on_change is not None:
            self._on_change()

    def status(self) -> dict[str, Any]:
        """What `GET /api/recording` answers."""
        recorder = self.recorder
        writer = recorder.writer if recorder is not None else None
        return {
            "active": recorder is not None,
            "file": writer.path.name if writer is not None and writer.path else self.last_file,
            "started": recorder.started if recorder is not None else None,
            "elapsed": time.time() - recorder.started if recorder is not None else None,
            "messages": writer.messages if writer is not None else None,
            "dropped": recorder.dropped if recorder is not None else None,
            "error": self.error,
            "directory": str(self.directory),
        }

    def listing(self) -> list[dict[str, Any]]:
        """Every recording, oldest first: name, size, start, duration, complete."""
        recorder = self.recorder
        current = recorder.writer.path if recorder is not None else None
        out = []
        for path in files.recordings(self.directory):
            try:
                if recorder is not None and path == current:  # growing: not scanned
                    start = files.start_of(path.name) or recorder.started
                    out.append({"name": path.name, "size": path.stat().st_size, "start": start,
                                "duration": max(0.0, time.time() - start), "complete": False,
                                "recording": True})
                else:
                    out.append({**asdict(files.describe(path)), "recording": False})
            except FileNotFoundError:  # deleted by the quota meanwhile
                continue
        return out


async def install(app: Any, settings: Settings, controller: RobotController,
                  stack: contextlib.AsyncExitStack) -> RecordingService:
    """The app's recording service (started now with `record`); its files end at shutdown."""
    board = app.state.demo
    truth: Truth | None = None
    if board is not None:
        def truth() -> tuple[float, float, float] | None:
            pose = board.truth.world()
            return None if pose is None else (pose.x, pose.y, pose.theta)
    service = RecordingService(settings, controller, asyncio.get_running_loop(), truth=truth)
    stack.push_async_callback(service.close)
    if settings.record:
        service.start()
    return service
