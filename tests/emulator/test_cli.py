"""`p3dx-emulator` as a real process: ready line, TCP and pty, clean exit on signals."""

from __future__ import annotations

import selectors
import shutil
import signal
import socket
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
import serial

from emulator.cli import build_parser, config_from_args
from protocol import FRAME_SIZE, ModeChangeRun, Result, encode

from .conftest import answer

STARTUP_S = 20.0
"""Generous: the process imports numpy on a loaded machine."""


def command() -> list[str]:
    """The installed console script, or the module if the script is not on this venv."""
    script = Path(sys.executable).with_name("p3dx-emulator")
    return [str(script)] if script.exists() else [sys.executable, "-m", "emulator.cli"]


class Running:
    """A started emulator process and its ready line."""

    def __init__(self, args: list[str]) -> None:
        self.process = subprocess.Popen(
            [*command(), *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        assert self.process.stdout is not None
        with selectors.DefaultSelector() as selector:
            selector.register(self.process.stdout, selectors.EVENT_READ)
            ready = selector.select(STARTUP_S)
        assert ready, "no ready line"
        self.ready = self.process.stdout.readline().strip()

    def stop(self, signum: int) -> int:
        """Send signum and wait for the exit code."""
        self.process.send_signal(signum)
        return self.process.wait(timeout=STARTUP_S)


@pytest.fixture
def start() -> Iterator[list[Running]]:
    """Start processes; any still alive at teardown is killed by its PID."""
    started: list[Running] = []
    yield started
    for running in started:
        if running.process.poll() is None:
            running.process.kill()
        running.process.wait(timeout=STARTUP_S)
        for stream in (running.process.stdout, running.process.stderr):
            if stream is not None:
                stream.close()


def test_tcp_ready_line_serves_and_exits_cleanly_on_sigterm(start: list[Running]) -> None:
    running = Running(["--tcp", "127.0.0.1:0"])
    start.append(running)
    prefix = "p3dx-emulator: listening on socket://127.0.0.1:"
    assert running.ready.startswith(prefix), running.ready
    port = int(running.ready.removeprefix(prefix))
    with socket.create_connection(("127.0.0.1", port), timeout=STARTUP_S) as client:
        client.sendall(encode(ModeChangeRun()))
        assert answer(client.recv(FRAME_SIZE)).result == Result.Ok
    assert running.stop(signal.SIGTERM) == 0


def test_pty_with_link_and_baud_and_exit_on_sigint(start: list[Running], tmp_path: Path) -> None:
    link = tmp_path / "ttyACM-emu"
    running = Running(["--pty", "--link", str(link), "--baud", "115200"])
    start.append(running)
    assert running.ready == f"p3dx-emulator: serial port {link}"
    with serial.Serial(str(link), 115200, timeout=STARTUP_S) as port:
        port.write(encode(ModeChangeRun()))
        assert answer(port.read(FRAME_SIZE)).result == Result.Ok
    assert running.stop(signal.SIGINT) == 0
    assert not link.exists()


def test_bad_flags_exit_with_an_error(start: list[Running]) -> None:
    result = subprocess.run(
        [*command(), "--tcp", "nonsense"], capture_output=True, text=True, timeout=STARTUP_S
    )
    assert result.returncode == 2 and "HOST:PORT" in result.stderr


def test_flags_and_profile_set_the_physical_robot(tmp_path: Path) -> None:
    profile = tmp_path / "robot.toml"
    profile.write_text("[robot]\nbaseline = 0.36\nwheel_circumference_left = 0.6\n")
    args = build_parser().parse_args(
        ["--tcp", "127.0.0.1:0", "--profile", str(profile), "--true-wheel-circumference-right",
         "0.61", "--seed", "5"]
    )
    config = config_from_args(args)
    assert (config.true_baseline, config.true_wheel_circumference_left) == (0.36, 0.6)
    assert (config.true_wheel_circumference_right, config.seed) == (0.61, 5)
    bad = tmp_path / "bad.toml"
    bad.write_text("[emulator]\ntrue_baseline = -1.0\n")
    with pytest.raises(ValueError, match="true_baseline"):
        config_from_args(build_parser().parse_args(["--pty", "--profile", str(bad)]))


def test_the_console_script_is_installed() -> None:
    assert shutil.which("p3dx-emulator", path=str(Path(sys.executable).parent))
