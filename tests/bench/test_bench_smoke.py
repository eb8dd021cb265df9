"""Every benchmark runs in its quick mode, so none of them can rot (no timing is asserted).

Each run must also clean up after itself: no thread, child process or fd left behind.
"""

import importlib
import math
import os
import threading
import time
from pathlib import Path

import pytest

from bench.__main__ import BENCHMARKS


def children() -> set[int]:
    """PIDs of this process's live children."""
    found = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == os.getpid() and fields[0] != "Z":
            found.add(int(stat.parent.name))
    return found


def open_fds() -> int:
    """How many file descriptors this process holds."""
    return len(os.listdir("/proc/self/fd"))


def settled(before: tuple[set[int], set[int], int], timeout: float = 10.0) -> tuple:
    """Threads, children and fd count once they are back to before (or the timeout)."""
    deadline = time.monotonic() + timeout
    while True:
        now = ({t.ident for t in threading.enumerate() if t.ident}, children(), open_fds())
        if (now[0] <= before[0] and now[1] <= before[1] and now[2] <= before[2]) or (
            time.monotonic() > deadline
        ):
            return now
        time.sleep(0.05)


@pytest.fixture(scope="module")
def uvloop_warmed() -> None:
    """uvloop keeps one pipe per process after its first loop in a thread: open it up front."""
    try:
        import uvloop
    except ImportError:  # nothing to warm
        return

    def one_loop() -> None:
        loop = uvloop.new_event_loop()
        loop.close()

    thread = threading.Thread(target=one_loop)
    thread.start()
    thread.join()


@pytest.mark.parametrize("name", BENCHMARKS)
def test_benchmark_quick_mode_produces_finite_figures(name: str, uvloop_warmed: None) -> None:
    module = importlib.import_module(f"bench.{name}")
    before = ({t.ident for t in threading.enumerate() if t.ident}, children(), open_fds())
    rows = module.run(quick=True)
    assert rows, f"{name} measured nothing"
    for row in rows:
        assert row.name and row.unit
        assert math.isfinite(row.value), f"{name}: {row.name} is {row.value}"
    threads, pids, fds = settled(before)
    assert threads <= before[0], f"{name} left threads: {threading.enumerate()}"
    assert pids <= before[1], f"{name} left child processes {pids - before[1]}"
    assert fds <= before[2], f"{name} left {fds - before[2]} file descriptors open"
