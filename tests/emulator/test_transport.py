"""The real-time transports: pty and TCP, reconnects, unplug/replug, pacing, faults."""

from __future__ import annotations

import os
import random
import socket
import time
from collections.abc import Callable
from pathlib import Path

import pytest
import serial

from emulator import Emulator, Mode
from emulator.transport import ByteFaults, EmulatorHandle, serve_pty, serve_tcp
from protocol import (
    FRAME_SIZE,
    Message,
    ModeChangeRun,
    Result,
    RunGetStatus,
    RunSetVelocity,
    crc_ok,
    encode,
)
from tests import waiting

from .conftest import answer

WAIT_S = 5.0
"""Generous bound for conditions that hold within milliseconds on a healthy machine."""


def exchange(port: serial.Serial, message: Message) -> int:
    """Write one request, read one answer, return its result code."""
    port.write(encode(message))
    frame = port.read(FRAME_SIZE)
    assert len(frame) == FRAME_SIZE and crc_ok(frame)
    return frame[39]


def open_port(url: str) -> serial.Serial:
    """A pyserial client, as the server opens the board."""
    return serial.serial_for_url(url, baudrate=115200, timeout=WAIT_S)


def wait_for(condition: Callable[[], bool], what: str) -> None:
    """Poll condition() until true, failing after WAIT_S."""
    waiting.wait_for(condition, WAIT_S, what, interval=0.002)


def test_pty_client_can_close_and_reopen_and_state_persists(pty_handle: EmulatorHandle) -> None:
    assert pty_handle.url.startswith("/dev/pts/")
    port = open_port(pty_handle.url)
    assert exchange(port, ModeChangeRun()) == Result.Ok
    port.close()
    port = open_port(pty_handle.url)
    assert exchange(port, RunGetStatus()) == Result.Ok  # still in Run: the board did not reset
    port.close()


def test_pty_link_unplug_fails_reads_and_replug_comes_back(tmp_path: Path) -> None:
    link = tmp_path / "ttyP3DX"
    with serve_pty(link=str(link)) as handle:
        assert handle.url == str(link) and link.is_symlink()
        port = open_port(handle.url)
        assert exchange(port, ModeChangeRun()) == Result.Ok
        handle.unplug()
        assert not link.exists()
        with pytest.raises(serial.SerialException):
            port.read(1)
        port.close()
        handle.replug()
        port = open_port(handle.url)
        assert exchange(port, RunGetStatus()) == Result.Ok  # state persisted
        port.close()
        handle.unplug()
        handle.replug(reset=True)
        port = open_port(handle.url)
        assert exchange(port, RunGetStatus()) == Result.Error_Command_NotAvailable  # Config again
        assert handle.emulator.mode is Mode.CONFIG
        port.close()
    assert not link.exists()


def test_tcp_with_pyserial_and_a_new_connection_replaces_the_old(
    tcp_handle: EmulatorHandle,
) -> None:
    assert tcp_handle.url.startswith("socket://127.0.0.1:")
    first = open_port(tcp_handle.url)
    assert exchange(first, ModeChangeRun()) == Result.Ok
    second = open_port(tcp_handle.url)
    assert exchange(second, RunGetStatus()) == Result.Ok  # same board, still in Run
    with pytest.raises(serial.SerialException, match="disconnected"):
        first.read(1)  # the board side closed the old connection
    second.close()
    first.close()


def test_tcp_unplug_closes_client_and_listener_and_replug_reuses_the_port(
    tcp_handle: EmulatorHandle,
) -> None:
    url = tcp_handle.url
    host, port_text = url.removeprefix("socket://").rsplit(":", 1)
    client = socket.create_connection((host, int(port_text)), timeout=WAIT_S)
    client.sendall(encode(ModeChangeRun()))
    assert len(client.recv(FRAME_SIZE)) == FRAME_SIZE
    tcp_handle.unplug()
    assert client.recv(1) == b""
    client.close()
    with pytest.raises(OSError):
        socket.create_connection((host, int(port_text)), timeout=WAIT_S).close()
    tcp_handle.replug()
    assert tcp_handle.url == url
    client = socket.create_connection((host, int(port_text)), timeout=WAIT_S)
    client.sendall(encode(RunGetStatus()))
    assert answer(client.recv(FRAME_SIZE)).result == Result.Ok
    client.close()


def test_paced_link_cannot_answer_faster_than_the_line() -> None:
    """At 9600 baud a request and its answer take at least 2 × 41 × 10 / 9600 s."""
    with serve_pty(baud=9600) as handle:
        port = open_port(handle.url)
        start = time.monotonic()
        assert exchange(port, ModeChangeRun()) == Result.Ok
        assert time.monotonic() - start >= 2 * FRAME_SIZE * 10 / 9600
        port.close()


def test_real_time_never_runs_ahead_of_the_wall_clock() -> None:
    start = time.monotonic()
    with serve_tcp() as handle:
        wait_for(lambda: handle.emulator.now > 0.05, "virtual time to move")
        with handle.lock:
            virtual = handle.emulator.now
        assert virtual <= time.monotonic() - start


def test_faults_are_seeded_per_byte_and_per_direction() -> None:
    stream = bytes(range(256)) * 4
    one = ByteFaults(0.1, 0.1, random.Random("7:host->board")).apply(stream)
    two = ByteFaults(0.1, 0.1, random.Random("7:host->board")).apply(stream)
    other = ByteFaults(0.1, 0.1, random.Random("7:board->host")).apply(stream)
    assert one == two != other
    assert len(one) < len(stream)
    assert ByteFaults(0.0, 0.0, random.Random(1)).apply(stream) == stream


def test_injected_faults_reach_the_board_exactly_as_seeded() -> None:
    """The board sees the host's bytes through the seeded host→board fault RNG, byte by byte."""
    requests = encode(ModeChangeRun()) + encode(RunSetVelocity(0.1, 0.0)) * 30
    expected = ByteFaults(0.02, 0.02, random.Random("42:host->board")).apply(requests)
    windows = len(expected) // FRAME_SIZE
    with serve_tcp(drop_rate=0.02, corrupt_rate=0.02, seed=42) as handle:
        host, port = handle.url.removeprefix("socket://").rsplit(":", 1)
        with socket.create_connection((host, int(port)), timeout=WAIT_S) as client:
            for i in range(0, len(requests), 41):
                client.sendall(requests[i : i + 41])
            wait_for(lambda: len(handle.emulator.received) == windows, "every window")
        with handle.lock:
            seen = b"".join(r.raw for r in handle.emulator.received)
    assert seen == expected[: windows * FRAME_SIZE]


def test_full_corruption_garbles_both_directions() -> None:
    with serve_pty(corrupt_rate=1.0, seed=3) as handle:
        port = open_port(handle.url)
        port.write(encode(ModeChangeRun()))
        answer = port.read(FRAME_SIZE)
        assert len(answer) == FRAME_SIZE and not crc_ok(answer)
        assert handle.emulator.received[-1].message is None  # the board saw a bad CRC
        assert handle.emulator.mode is Mode.CONFIG
        port.close()


def test_bad_arguments_are_refused_before_anything_starts() -> None:
    with pytest.raises(ValueError, match="drop_rate"):
        serve_tcp(drop_rate=1.5)
    with pytest.raises(ValueError, match="corrupt_rate"):
        serve_pty(corrupt_rate=-0.1)
    with pytest.raises(ValueError, match="baud"):
        serve_tcp(baud=0)
    with serve_tcp() as handle, pytest.raises(ValueError, match="drop_rate"):
        handle.set_faults(drop_rate=float("nan"))
    with pytest.raises(ValueError, match="finite"):
        Emulator().advance(-1.0)


def test_handles_release_their_fds_and_close_twice() -> None:
    before = len(os.listdir("/proc/self/fd"))
    for serve in (serve_pty, serve_tcp):
        handle = serve()
        port = open_port(handle.url) if serve is serve_pty else None
        handle.close()
        handle.close()
        if port is not None:
            port.close()
    assert len(os.listdir("/proc/self/fd")) == before


def test_pty_replug_comes_back_at_the_same_device_once_the_host_let_go(
    pty_handle: EmulatorHandle,
) -> None:
    url = pty_handle.url
    port = open_port(url)
    assert exchange(port, ModeChangeRun()) == Result.Ok
    pty_handle.unplug()
    with pytest.raises(serial.SerialException):
        port.read(1)
    port.close()  # the host lets go of the dead port, as a server does
    pty_handle.replug()
    assert pty_handle.url == url
    port = open_port(pty_handle.url)
    assert exchange(port, RunGetStatus()) == Result.Ok
    port.close()
