"""`p3dx-emulator` as a real process: ready line, TCP and pty, clean exit on signals."""

from __future__ import annotations

import json
import selectors
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import serial

from emulator.cli import build_parser, config_from_args
from protocol import (
    FRAME_SIZE,
    MessageType,
    ModeChangeRun,
    Result,
    RunGetStatus,
    RunSetVelocity,
    encode,
)

from .conftest import answer, recv_frame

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
            [*command(), *args], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, text=True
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
        for stream in (running.process.stdin, running.process.stdout, running.process.stderr):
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


def tcp_port(running: Running) -> int:
    """The port of a --tcp 127.0.0.1:0 emulator, from its ready line."""
    prefix = "p3dx-emulator: listening on socket://127.0.0.1:"
    assert running.ready.startswith(prefix), running.ready
    return int(running.ready.removeprefix(prefix))


def test_with_no_option_but_tcp_it_is_the_paced_overrunning_stalling_board(
    start: list[Running],
) -> None:
    """Over a real socket: two frames back to back lose the second (then the next is fine),
    an exchange takes two frame times at least, and the HAL clock (delta_millis) loses
    2 or 3 ms to every answer, the control loop with it."""
    running = Running(["--tcp", "127.0.0.1:0"])
    start.append(running)
    with socket.create_connection(("127.0.0.1", tcp_port(running)), timeout=STARTUP_S) as client:
        client.sendall(encode(ModeChangeRun()))
        assert answer(recv_frame(client)).result == Result.Ok
        client.sendall(encode(RunGetStatus()) + encode(RunSetVelocity(0.0, 0.0)))
        first, second = answer(recv_frame(client)), answer(recv_frame(client))
        assert (first.type, first.result) == (MessageType.Response, Result.Ok)
        assert (second.type, second.result) == (MessageType.None_, Result.Error_UART_Overrun)
        deltas, stamps = [], []
        for _ in range(60):
            client.sendall(encode(RunGetStatus()))
            status = answer(recv_frame(client))
            stamps.append(time.monotonic())
            assert (status.type, status.result) == (MessageType.Response, Result.Ok)
            deltas.append(status.delta_millis)
    elapsed_ms = (stamps[-1] - stamps[0]) * 1000
    assert elapsed_ms >= 59 * 2 * FRAME_SIZE * 10 / 115200 * 1000  # paced: 7.1 ms or more
    assert sum(deltas[1:]) < elapsed_ms - 59  # ≥ 2 ms lost per answer, less stamp jitter
    assert running.stop(signal.SIGTERM) == 0


def test_help_documents_the_controls_and_the_missing_fault_pin() -> None:
    result = subprocess.run([*command(), "--help"], capture_output=True, text=True,
                            timeout=STARTUP_S)
    assert result.returncode == 0
    for text in ("--control", "user-press", "user-release", "motors-press", "motors-release",
                 "uart-error pe|ne|fe|ore|rto", "battery VOLTS", "dump", "200 ms", ">= 2 s",
                 "no interrupt", "fault pins", "--baud 0"):
        assert text in result.stdout, text


def stderr_line(running: Running, prefix: str) -> str:
    """The next stderr line starting with prefix (others skipped), within STARTUP_S."""
    stream = running.process.stderr
    assert stream is not None
    deadline = time.monotonic() + STARTUP_S
    with selectors.DefaultSelector() as selector:
        selector.register(stream, selectors.EVENT_READ)
        while time.monotonic() < deadline:
            if selector.select(max(0.0, deadline - time.monotonic())):
                line = stream.readline()
                assert line, "stderr closed"
                if line.startswith(prefix):
                    return line.strip()
    raise AssertionError(f"no stderr line starting {prefix!r}")


def dumped(running: Running) -> dict[str, object]:
    """The state a dump printed."""
    state = json.loads(stderr_line(running, "p3dx-emulator: state ").split(" ", 2)[2])
    assert isinstance(state, dict)
    return state


def control(running: Running, line: str) -> None:
    """One command on the emulator's stdin."""
    assert running.process.stdin is not None
    running.process.stdin.write(line + "\n")
    running.process.stdin.flush()


def test_control_reads_commands_on_stdin(start: list[Running]) -> None:
    running = Running(["--tcp", "127.0.0.1:0", "--control"])
    start.append(running)
    with socket.create_connection(("127.0.0.1", tcp_port(running)), timeout=STARTUP_S) as client:
        control(running, "battery 11.7")
        assert stderr_line(running, "p3dx-emulator: control:") == (
            "p3dx-emulator: control: ok battery 11.7")
        control(running, "fault-pin")
        assert "unknown command 'fault-pin'" in stderr_line(running, "p3dx-emulator: control:")
        control(running, "uart-error fe")
        frame = answer(recv_frame(client))
        assert (frame.type, frame.result) == (MessageType.None_, Result.Error_UART_Frame)
        stderr_line(running, "p3dx-emulator: control: ok uart-error fe")
        control(running, "user-press")
        stderr_line(running, "p3dx-emulator: control: ok user-press")
        control(running, "dump")
        assert dumped(running)["user_button"] == "down"
        control(running, "user-release")
        stderr_line(running, "p3dx-emulator: control: ok user-release")
        control(running, "user-short")  # the board holds it 300 HAL ms: Emergency_Begin
        stderr_line(running, "p3dx-emulator: control: ok user-short")
        state: dict[str, object] = {}
        deadline = time.monotonic() + STARTUP_S
        while state.get("user_button") != "up" and time.monotonic() < deadline:
            control(running, "dump")
            state = dumped(running)
        assert state["mode"] == "emergency" and state["previous_mode"] == "config"
        assert state["battery_volts"] == pytest.approx(11.7, abs=0.01)
        client.sendall(encode(ModeChangeRun()))
        assert answer(recv_frame(client)).result == Result.Error_Command_NotAvailable
    assert running.stop(signal.SIGINT) == 0
