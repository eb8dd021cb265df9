"""A velocity decided before the link went down never goes out after it came back."""

from __future__ import annotations

import pytest

from p3dx_web.core.types import Twist
from p3dx_web.link.queue import LinkQueue
from p3dx_web.link.wire import LinkClosed


def test_a_command_from_before_a_reconnect_is_refused_and_a_fresh_one_goes_in() -> None:
    queue = LinkQueue(0.02)
    queue.accepting = True
    before = queue.epoch
    queue.close(LinkClosed("unplugged"))
    queue.accepting = True  # the link came back up
    stale = queue.put_velocity(Twist(0.3, 0.0), "the link went down", before)
    with pytest.raises(LinkClosed, match="went down"):
        stale.result(timeout=1)
    fresh = queue.put_velocity(Twist(0.1, 0.0), "the link went down", queue.epoch)
    unchecked = queue.put_velocity(Twist(0.2, 0.0), "the link went down")
    assert not fresh.done() and not unchecked.done()  # queued: they replace each other
