"""Terminal logging: the CLI shows the link's troubles with the OS reason, once per reason."""

from __future__ import annotations

import errno
import logging
import os
import selectors
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import serial

from emulator.transport import EmulatorHandle
from p3dx_web.core.logs import RepeatLimiter, os_reason

from .conftest import controller_of, running_client, server_settings, wait_for

ROOT = Path(__file__).resolve().parents[2]
CLI = "from p3dx_web.cli import main; raise SystemExit(main())"


def read_stderr_until(process: subprocess.Popen[str], needle: str, timeout: float) -> str:
    """stderr lines up to the one holding needle (AssertionError after timeout)."""
    assert process.stderr is not None
    seen = ""
    deadline = time.monotonic() + timeout
    with selectors.DefaultSelector() as selector:
        selector.register(process.stderr, selectors.EVENT_READ)
        while needle not in seen:
            left = deadline - time.monotonic()
            if left <= 0 or not selector.select(left):
                raise AssertionError(f"{needle!r} not logged; stderr so far:\n{seen}")
            line = process.stderr.readline()
            if not line:
                raise AssertionError(f"p3dx-web exited; stderr:\n{seen}")
            seen += line
    return seen


def test_a_missing_port_is_logged_with_the_os_reason_once(tmp_path: Path) -> None:
    missing = tmp_path / "ttyACM9"
    process = subprocess.Popen(
        [sys.executable, "-c", CLI, "--serial", str(missing), "--port", "0", "--no-viser"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        logged = read_stderr_until(process, "No such file or directory", timeout=60)
        time.sleep(1.5)  # the link retries with backoff: many attempts, one line
    finally:
        os.kill(process.pid, signal.SIGTERM)
        _, rest = process.communicate(timeout=20)
    lines = [line for line in (logged + rest).splitlines() if str(missing) in line]
    assert "WARNING" in lines[0] and "retrying" in lines[0]
    assert len(lines) == 1


def test_permission_denied_names_the_dialout_group() -> None:
    exc = serial.SerialException(errno.EACCES, "could not open port /dev/ttyACM0: denied")
    assert os_reason(exc) == ("permission denied: add yourself to the dialout group "
                              "(`sudo usermod -aG dialout $USER`), then log in again")
    wrapped = serial.SerialException("could not open port: [Errno 2] No such file")
    assert os_reason(wrapped) == "No such file or directory"


def test_repeats_are_held_back_and_counted(caplog: pytest.LogCaptureFixture) -> None:
    limiter = RepeatLimiter(logging.getLogger("p3dx_web.test"), interval=0.2)
    with caplog.at_level(logging.INFO, logger="p3dx_web.test"):
        for _ in range(5):
            limiter.log(logging.INFO, "k", "same thing")
        time.sleep(0.3)
        limiter.log(logging.INFO, "k", "same thing")
    messages = [r.getMessage() for r in caplog.records]
    assert messages == ["same thing", "same thing (and 4 more like it in the last 0.2 s)"]


def test_link_down_and_back_are_logged_with_the_reason(
    board: EmulatorHandle, caplog: pytest.LogCaptureFixture
) -> None:
    with caplog.at_level(logging.INFO, logger="p3dx_web"), \
            running_client(server_settings(board)) as client:
        controller = controller_of(client)
        client.post("/api/emergency", json={"active": True})
        board.unplug()
        wait_for(lambda: not controller.link.connected, what="link down")
        board.replug()
        wait_for(lambda: controller.link.ready, what="link back")
    messages = [(r.levelname, r.getMessage()) for r in caplog.records]
    down = [m for level, m in messages if m.startswith("link down") and level == "WARNING"]
    assert down and "reconnecting" in down[0]
    assert any(m.startswith("link up") and "(reconnect 1)" in m for _, m in messages)
    assert any(level == "WARNING" and m == "e-stop latched by api" for level, m in messages)
    assert any("profile pushed" in m for _, m in messages)
