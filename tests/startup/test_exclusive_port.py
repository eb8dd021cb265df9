"""One owner per serial port: a second server on a port in use stops at start-up (exit 2, one
line naming the holder); bytes a prober left on the port before our first frame are counted."""

from __future__ import annotations

import errno
import fcntl
import logging
import os
import struct
import subprocess
import sys
import termios
from collections.abc import Iterator
from pathlib import Path

import pytest
import serial

from emulator import Emulator, EmulatorConfig
from emulator.transport import EmulatorHandle, serve_pty
from p3dx_web.core.settings import Settings
from p3dx_web.link import ports
from p3dx_web.startup.commands import resolve_serial
from tests.waiting import wait_for
from tests.web.conftest import running_client, server_settings

REPO = Path(__file__).resolve().parents[2]
SCRIPT = Path(sys.executable).with_name("p3dx-web")
"""The installed console script (named p3dx-web, as the holder is then named)."""


def command() -> list[str]:
    if SCRIPT.exists():
        return [str(SCRIPT)]
    return [sys.executable, "-c", "import sys; from p3dx_web.cli import main; sys.exit(main())"]


def environment() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(REPO), "PYTHONUNBUFFERED": "1"}


@pytest.fixture
def board() -> Iterator[EmulatorHandle]:
    handle = serve_pty(Emulator(EmulatorConfig()))
    yield handle
    handle.close()


def start_server(url: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [*command(), "--serial", url, "--port", "0", "--no-viser", "--no-foxglove"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=environment(), cwd=REPO)


def test_open_port_is_exclusive_on_a_pty(board: EmulatorHandle) -> None:
    first = ports.open_port(board.url, baudrate=115200, timeout=0.01)
    try:
        with pytest.raises(ports.PortBusy) as busy:
            ports.open_port(board.url, baudrate=115200, timeout=0.01)
        assert "is in use by another program" in str(busy.value)
        assert busy.value.errno in (errno.EWOULDBLOCK, errno.EAGAIN)
        with pytest.raises(ports.PortBusy):
            ports.check_free(board.url)
    finally:
        first.close()
    ports.check_free(board.url)  # closed: free again
    again = ports.open_port(board.url, baudrate=115200, timeout=0.01)
    again.close()


def test_a_second_server_on_the_same_pty_stops_at_start_up(board: EmulatorHandle) -> None:
    first = start_server(board.url)
    try:
        assert first.stdout is not None
        ready = first.stdout.readline()  # blocks until the ready line (or the process ends)
        assert "dashboard at" in ready, (ready, first.poll())
        second = subprocess.run(
            [*command(), "--serial", board.url, "--port", "0", "--no-viser", "--no-foxglove"],
            capture_output=True, text=True, timeout=60, env=environment(), cwd=REPO)
        assert second.returncode == 2, (second.stdout, second.stderr)
        assert second.stdout == ""
        lines = second.stderr.strip().splitlines()
        assert len(lines) == 1, second.stderr
        assert f"the port {board.url} is in use by another program" in lines[0]
        assert f"(pid {first.pid})" in lines[0]
        if SCRIPT.exists():
            assert f"p3dx-web (pid {first.pid})" in lines[0]
        assert first.poll() is None  # the owner goes on
    finally:
        first.terminate()
        first.communicate(timeout=30)


def _waiting(fd: int) -> int:
    count: int = struct.unpack("I", fcntl.ioctl(fd, termios.FIONREAD, b"\0\0\0\0"))[0]
    return count


def test_bytes_a_prober_left_before_the_first_frame_are_counted(board: EmulatorHandle) -> None:
    """A prober (ModemManager's AT commands) writes into the board and leaves its answer on
    the port; the server counts those bytes and still brings the link up."""
    prober = os.open(board.url, os.O_RDWR | os.O_NOCTTY)
    try:
        os.write(prober, b"AT\r\n" * 11)  # 44 bytes: one 41-byte window and 3 more
        wait_for(lambda: _waiting(prober) >= 41, timeout=10.0, what="the board's answer")
        left = _waiting(prober)
    finally:
        os.close(prober)  # without reading: the answer stays on the port
    with running_client(server_settings(board)) as client:
        link = client.get("/api/state").json()["link"]
        assert link["early_bytes"] == left
        assert link["connected"] is True


def test_a_tcp_url_is_not_locked() -> None:
    """socket:// has no device to lock: exclusive is pyserial's no-op there, not an error."""
    with pytest.raises(serial.SerialException) as refused:
        ports.open_port("socket://127.0.0.1:1", timeout=0.01)
    assert not isinstance(refused.value, ports.PortBusy)


def test_permission_denied_is_the_dialout_line() -> None:
    """EACCES as pyserial raises it (root is never refused here, so the error is built)."""
    refused = serial.SerialException(errno.EACCES, "could not open port /dev/ttyACM0: [Errno "
                                                   "13] Permission denied: '/dev/ttyACM0'")
    problem = ports.classify("/dev/ttyACM0", refused)
    assert isinstance(problem, ports.PortDenied)
    assert str(problem) == ("cannot open /dev/ttyACM0: permission denied; add yourself to the "
                            "dialout group (`sudo usermod -aG dialout $USER`), then log in again")


def test_a_program_holding_the_port_without_a_lock_is_named(
        board: EmulatorHandle, caplog: pytest.LogCaptureFixture) -> None:
    """A serial terminal takes no lock: the port opens, and the log names who else has it."""
    mine = os.open(board.url, os.O_RDWR | os.O_NOCTTY)
    try:
        assert ports.holders(board.url) == []  # this process is left out of its own look
    finally:
        os.close(mine)
    opener = (f"import os, sys; os.open({board.url!r}, os.O_RDWR | os.O_NOCTTY); "
              "print('open', flush=True); sys.stdin.read()")
    child = subprocess.Popen([sys.executable, "-c", opener], stdin=subprocess.PIPE,
                             stdout=subprocess.PIPE, text=True)
    logger = logging.getLogger("p3dx_web.startup")
    logger.addHandler(caplog.handler)  # p3dx_web's own handler may stop propagation
    try:
        assert child.stdout is not None and child.stdout.readline() == "open\n"
        assert resolve_serial(Settings(serial=board.url)) == board.url
        assert "is also open in" in caplog.text and f"(pid {child.pid})" in caplog.text, \
            caplog.text
    finally:
        logger.removeHandler(caplog.handler)
        child.communicate("", timeout=10)
