"""`OdometryKeeper`: the host pose at a low steady rate while the board answers no status.

Status answers come only in Run. In Config, in Emergency, with the link down or the board
silent, the keeper publishes a held odometry message (`HostOdometry.held`: the pose now,
`stale`, no twist) every `PERIOD` s once the latest status message is older than
`HOLD_AFTER` (the REST answers are stale from `stale_after`, three poll periods), so
`/ws/odometry`, Foxglove's /odometry and ROS 2's `odometry` keep a pose (as drivers do;
ROS 2 gets it with zero twist). A replay has no such gaps to fill.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from typing import Any, Protocol

from p3dx_web.core import events
from p3dx_web.odometry.host import HostOdometry

PERIOD = 0.2
"""s: 5 Hz."""
STALE_POLLS = 3
"""Poll periods without a status answer after which the latest odometry is stale."""
HOLD_AFTER = 0.4
"""s without a status answer before the held pose goes out (at least `stale_after`): a
hiccup in Run (a slow answer, a realignment) puts no zero twist between two answers."""


def stale_after(poll_hz: float) -> float:
    """Seconds after which the latest status message is stale (three poll periods)."""
    return STALE_POLLS / poll_hz


class OdometrySource(Protocol):
    """What the keeper reads (the controller)."""

    odometry: HostOdometry
    latest_odometry: dict[str, Any] | None
    bus: events.EventBus


class OdometryKeeper:
    """An asyncio task publishing held odometry while no status answer is fresh."""

    def __init__(self, source: OdometrySource, *, stale_after: float,
                 period: float = PERIOD) -> None:
        self.source = source
        self.hold_after = max(stale_after, HOLD_AFTER)
        self.period = period
        self.sent = 0
        self._task: asyncio.Task[None] | None = None

    def start(self) -> None:
        """Start publishing on the running loop."""
        self._task = asyncio.get_running_loop().create_task(self._run(), name="odometry-keeper")

    async def stop(self) -> None:
        """Stop publishing."""
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
            self._task = None

    def tick(self, now: float) -> bool:
        """Publish a held message if the latest status message is stale; whether it did."""
        source = self.source
        latest = source.latest_odometry
        if latest is not None and now - float(latest["stamp"]) <= self.hold_after:
            return False
        message = source.odometry.held(now, latest)
        source.bus.publish(events.Odometry(now, message, held=True))
        self.sent += 1
        return True

    async def _run(self) -> None:
        while True:
            self.tick(time.time())
            await asyncio.sleep(self.period)
