"""Fixtures for the emulator tests: the board in virtual time, or behind a real pty or TCP port."""

from __future__ import annotations

import itertools
import math
import socket
import threading
import time
from collections.abc import Iterator

import pytest
import serial

from emulator import Emulator, EmulatorConfig, Mode, load_profile
from emulator.transport import EmulatorHandle, serve_pty, serve_tcp
from protocol import (
    FRAME_SIZE,
    ConfigRobot,
    Message,
    ModeChangeRun,
    Response,
    Result,
    crc_ok,
    decode,
    encode,
    frame_crc,
)

LINE_BAUD = 115200
READ_TIMEOUT_S = 5.0
"""Generous: only a broken emulator ever waits this long."""


class Board:
    """A board to talk to: bytes in, answer frames out; every answer's CRC is checked."""

    emulator: Emulator

    def send(self, data: bytes, answers: int) -> list[bytes]:
        """Send raw bytes and collect exactly `answers` 41-byte answer frames."""
        raise NotImplementedError

    def request(self, message: Message, *, crc: bool = True) -> Response:
        """Send one message, return its one answer."""
        (frame,) = self.send(encode(message, crc=crc), 1)
        response = decode(frame)
        assert isinstance(response, Response)
        return response

    def wait(self, seconds: float) -> None:
        """Let the board run for seconds (virtual or real)."""
        time.sleep(seconds)

    def ok(self, *messages: Message) -> None:
        """Send each message and require Result.Ok."""
        for message in messages:
            assert self.request(message).result == Result.Ok, message

    @staticmethod
    def check(frames: bytes) -> list[bytes]:
        """Split answer bytes into frames, asserting each carries a correct CRC."""
        assert len(frames) % FRAME_SIZE == 0, len(frames)
        split = [frames[i : i + FRAME_SIZE] for i in range(0, len(frames), FRAME_SIZE)]
        for frame in split:
            assert crc_ok(frame), frame.hex()
        return split


class VirtualBoard(Board):
    """The pure model: bytes arrive at once, then the host waits until the answers are out."""

    def __init__(self, emulator: Emulator) -> None:
        self.emulator = emulator

    def wait(self, seconds: float) -> None:
        self.emulator.advance(seconds)

    def send(self, data: bytes, answers: int) -> list[bytes]:
        frames = self.check(exchange(self.emulator, data))
        assert len(frames) == answers
        return frames


def exchange(emulator: Emulator, data: bytes) -> bytes:
    """Feed bytes, then wait (virtual time) until everything the board sends is out."""
    return emulator.feed(data) + emulator.settle()


def send(emulator: Emulator, message: Message) -> Response:
    """One request, one answer, in virtual time (the host waits for the whole answer)."""
    response = decode(exchange(emulator, encode(message)))
    assert isinstance(response, Response)
    return response


def feed_paced(emulator: Emulator, data: bytes, baud: int = 115200) -> bytes:
    """Bytes written back to back at line rate: each arrives 10/baud s after the previous."""
    out = bytearray()
    for byte in data:
        out += emulator.advance(10 / baud)
        out += emulator.feed(bytes((byte,)))
    return bytes(out)


class WireBoard(Board):
    """A pyserial client on the emulator's real pty."""

    def __init__(self, handle: EmulatorHandle) -> None:
        self.handle = handle
        self.emulator = handle.emulator
        self.port = serial.serial_for_url(handle.url, baudrate=115200, timeout=READ_TIMEOUT_S)

    def send(self, data: bytes, answers: int) -> list[bytes]:
        self.port.write(data)
        wanted = answers * FRAME_SIZE
        got = self.port.read(wanted) if wanted else b""
        assert len(got) == wanted, f"wanted {wanted} bytes, got {len(got)}"
        return self.check(got)

    def close(self) -> None:
        """Close the client port."""
        self.port.close()


class SocketBoard(WireBoard):
    """A plain TCP client (pyserial's socket:// close sleeps 0.3 s; the bytes are the same)."""

    def __init__(self, handle: EmulatorHandle) -> None:
        self.handle = handle
        self.emulator = handle.emulator
        host, port = handle.url.removeprefix("socket://").rsplit(":", 1)
        self.sock = socket.create_connection((host, int(port)), timeout=READ_TIMEOUT_S)

    def send(self, data: bytes, answers: int) -> list[bytes]:
        self.sock.sendall(data)
        wanted = answers * FRAME_SIZE
        got = bytearray()
        while len(got) < wanted:
            chunk = self.sock.recv(wanted - len(got))
            assert chunk, f"connection closed after {len(got)} of {wanted} bytes"
            got += chunk
        return self.check(bytes(got))

    def close(self) -> None:
        """Close the socket."""
        self.sock.close()


def answer(frame: bytes) -> Response:
    """Decode a board answer, which is always a Response (type Response or None_)."""
    response = decode(frame)
    assert isinstance(response, Response)
    return response


def recv_frame(client: socket.socket) -> bytes:
    """Exactly one 41-byte frame from a socket."""
    got = b""
    while len(got) < FRAME_SIZE:
        chunk = client.recv(FRAME_SIZE - len(got))
        assert chunk, "connection closed"
        got += chunk
    return got


def raw_frame(type_id: int, body: bytes = bytes(36), crc: int | None = None) -> bytes:
    """A 41-byte frame of any type byte, with a correct CRC unless crc is given."""
    unsigned = bytes((type_id, 0, 0, 0, 0)) + body
    value = frame_crc(unsigned) if crc is None else crc
    return unsigned[:1] + value.to_bytes(4, "little") + unsigned[5:]


def snapshot(emulator: Emulator) -> tuple[object, ...]:
    """Everything a refused message must leave alone."""
    fw = emulator.firmware
    return (
        fw.state.mode,
        fw.state.previous_mode,
        fw.state.setpoints,
        fw.state.robot,
        fw.state.led,
        tuple(pid.gains for pid in fw.pids),
        fw.state.control_running,
        tuple(m.enabled for m in emulator.hardware.motors),
        tuple(e.running for e in emulator.hardware.encoders),
    )


def drive_config(emulator: Emulator | None = None, robot: ConfigRobot | None = None) -> Emulator:
    """Configure a virtual board with the demo profile (or another geometry) and put it in Run."""
    board = VirtualBoard(emulator or Emulator())
    profile = load_profile()
    board.ok(robot or profile.robot, profile.pid, profile.led, ModeChangeRun())
    assert board.emulator.mode is Mode.RUN
    return board.emulator


@pytest.fixture(autouse=True)
def no_leaked_threads() -> Iterator[None]:
    """Every emulator thread a test starts is gone when it ends."""
    yield
    alive = [t for t in threading.enumerate() if t.name == "p3dx-emulator"]
    assert not alive, f"leaked emulator threads: {alive}"


@pytest.fixture
def emulator() -> Emulator:
    """A fresh board at power-up, in virtual time."""
    return Emulator(EmulatorConfig(seed=1))


@pytest.fixture(params=["virtual", "pty", "tcp"])
def board(request: pytest.FixtureRequest) -> Iterator[Board]:
    """The same board reached three ways: feed() in virtual time, a real pty, a real socket
    (both paced at 115200 baud, so a byte sent during an answer is held or overruns)."""
    if request.param == "virtual":
        yield VirtualBoard(Emulator(EmulatorConfig(seed=1)))
        return
    serve = serve_pty if request.param == "pty" else serve_tcp
    with serve(emulator=Emulator(EmulatorConfig(seed=1)), baud=LINE_BAUD) as handle:
        wire = WireBoard(handle) if request.param == "pty" else SocketBoard(handle)
        try:
            yield wire
        finally:
            wire.close()


@pytest.fixture
def pty_handle() -> Iterator[EmulatorHandle]:
    """The emulator behind a real pty, closed after the test."""
    with serve_pty() as handle:
        yield handle


@pytest.fixture
def tcp_handle() -> Iterator[EmulatorHandle]:
    """The emulator behind a real TCP listener on loopback, closed after the test."""
    with serve_tcp() as handle:
        yield handle


def heading_turned(samples: list[float]) -> float:
    """Total signed angle turned through a list of wrapped headings."""
    return sum(math.remainder(b - a, math.tau) for a, b in itertools.pairwise(samples))
