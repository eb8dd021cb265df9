"""`p3dx-web --demo` as a real process: ready line, health, viser, the example, clean SIGTERM."""

from __future__ import annotations

import os
import re
import selectors
import signal
import socket
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "01_drive_square.py"
CLI = "from p3dx_web.cli import main; raise SystemExit(main())"
READY = re.compile(r"p3dx-web: dashboard at (http://127\.0\.0\.1:\d+/)")


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port: int = probe.getsockname()[1]
        return port


def read_line(process: subprocess.Popen[str], timeout: float) -> str:
    """One stdout line, or AssertionError if none comes within timeout."""
    assert process.stdout is not None
    with selectors.DefaultSelector() as selector:
        selector.register(process.stdout, selectors.EVENT_READ)
        if not selector.select(timeout):
            raise AssertionError("no ready line from p3dx-web --demo")
    return process.stdout.readline()


@pytest.fixture
def demo() -> Iterator[tuple[str, subprocess.Popen[str]]]:
    """A demo server process on free ports; ended by its PID."""
    process = subprocess.Popen(
        [sys.executable, "-c", CLI, "--demo", "--port", "0", "--viser-port", str(free_port())],
        stdout=subprocess.PIPE, text=True, cwd=ROOT,
    )
    try:
        line = read_line(process, timeout=60)
        match = READY.search(line)
        assert match, line
        yield match.group(1), process
    finally:
        if process.poll() is None:
            os.kill(process.pid, signal.SIGKILL)
        process.wait(timeout=10)
        assert process.stdout is not None
        process.stdout.close()


@pytest.mark.slow
def test_demo_serves_health_viser_and_the_example_drives_a_square(
    demo: tuple[str, subprocess.Popen[str]],
) -> None:
    url, process = demo
    assert httpx.get(url + "api/health").json()["status"] == "ok"
    info = httpx.get(url + "api/info").json()
    assert info["demo"] is True and info["viser_url"]
    assert httpx.get(info["viser_url"], timeout=10).status_code == 200
    run = subprocess.run(
        [sys.executable, str(EXAMPLE), "--url", url.rstrip("/"), "--side", "0.3", "--speed", "0.3"],
        capture_output=True, text=True, timeout=90,
    )
    assert run.returncode == 0, run.stderr
    assert "odometry seq=" in run.stdout and "done:" in run.stdout
    state = httpx.get(url + "api/state").json()
    assert state["mode"] == "run"
    travelled = state["odometry"]["pose"]
    assert abs(travelled["x"]) < 0.3 and abs(travelled["y"]) < 0.3  # back near the start
    os.kill(process.pid, signal.SIGTERM)
    assert process.wait(timeout=20) == 0
