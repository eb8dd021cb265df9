"""`p3dx-web --demo --record DIR` and `--replay FILE` as real processes: SIGKILL, bad files."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

pytest.importorskip("mcap", reason="the record extra is not installed")

from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader

from p3dx_web.recording.recover import recover
from p3dx_web.recording.replay import check
from tests.web.test_demo import CLI, READY, ROOT, read_line

KILL_LOSS = 2.0
"""s: what a SIGKILL may lose at most (the issue's bound)."""


def cli(*args: str) -> subprocess.Popen[str]:
    """p3dx-web with args, stdout and stderr captured."""
    return subprocess.Popen([sys.executable, "-c", CLI, *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=ROOT)


def last_readable(path: Path) -> tuple[int, float]:
    """(messages, last log time in s) mcap's non-seeking reader gets from a cut file."""
    count, last = 0, 0.0
    with path.open("rb") as stream:
        try:
            for _s, _c, message in NonSeekingReader(stream).iter_messages(log_time_order=False):
                count, last = count + 1, max(last, message.log_time / 1e9)
        except McapError:
            pass  # the cut: EndOfFile inside the chunk being written
    return count, last


@pytest.mark.slow
def test_sigkill_loses_at_most_two_seconds(tmp_path: Path) -> None:
    process = cli("--demo", "--no-viser", "--port", "0", "--record", str(tmp_path))
    try:
        match = READY.search(read_line(process, timeout=60))
        assert match, "no ready line"
        base = match.group(1)
        httpx.post(base + "api/mode", json={"mode": "run"}, timeout=10)
        time.sleep(4.0)
        status = httpx.get(base + "api/recording", timeout=10).json()
        assert status["active"] is True
        killed = time.time()
        os.kill(process.pid, signal.SIGKILL)
    finally:
        if process.poll() is None:
            os.kill(process.pid, signal.SIGKILL)
        process.wait(timeout=10)
    [path] = tmp_path.iterdir()
    count, last = last_readable(path)
    assert count > 100
    assert killed - last <= KILL_LOSS, f"lost {killed - last:.2f} s"
    recovered = tmp_path / "recovered.mcap"
    assert recover(path, recovered) == count
    assert check(recovered) > 50  # the recovered copy replays
    replay = cli("--replay", str(path))
    _out, err = replay.communicate(timeout=60)
    assert replay.returncode == 2 and "cut short" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("content", [b"", b"not an mcap file at all" * 10, b"\x89MCAP0\r\n"])
def test_replay_of_a_bad_file_is_one_error_line_and_exit_2(tmp_path: Path,
                                                           content: bytes) -> None:
    path = tmp_path / "bad.mcap"
    path.write_bytes(content)
    process = cli("--replay", str(path), "--no-viser", "--port", "0")
    out, err = process.communicate(timeout=60)
    assert process.returncode == 2 and out == ""
    [line] = err.strip().splitlines()
    assert line.startswith(f"p3dx-web: cannot replay {path}: ")


def test_replay_of_a_missing_file(tmp_path: Path) -> None:
    process = cli("--replay", str(tmp_path / "nothing.mcap"), "--no-viser")
    _out, err = process.communicate(timeout=60)
    assert process.returncode == 2 and "No such file" in err
