"""Command latency: a `/ws/teleop` message → its Run_SetVelocity frame at the port, and e-stop.

Everything runs in this process so one clock (`time.perf_counter`) stamps both ends: the real
app under uvicorn in a thread, the emulator behind `serve_pty` at 115200 baud in its thread,
and the clients here. The start is taken twice: when the client sends (loopback), and when
`TeleopHub.handle` (or `RobotController.emergency`) gets the message on the server (a thin
wrapper set on the live instance). The end is when the link thread hands the frame to its
serial port's `write` (`FramedPort`'s port is wrapped from outside). The board
side cannot give a first-byte time: with `baud` the transport feeds a window only once its
last byte is due, 3.56 ms after the first.
"""

from __future__ import annotations

import contextlib
import json
import random
import struct
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import httpx
from websockets.sync.client import ClientConnection, connect

from emulator import DEMO_PROFILE_PATH, Emulator, EmulatorConfig
from emulator.transport import serve_pty
from p3dx_web.core.settings import Settings
from p3dx_web.link.wire import FramedPort
from protocol import FRAME_SIZE, MessageType, ProtocolError, decode

from .common import Row, percentile
from .rig import enter_run, live_server, wait_for

FRAME_MS = 41 * 10 / 115200 * 1e3


def _f32(value: float) -> float:
    """value as the wire carries it."""
    result: float = struct.unpack("<f", struct.pack("<f", value))[0]
    return result


def _velocity_is(linear: float) -> Callable[[Any], bool]:
    """A matcher for the Run_SetVelocity frame carrying linear."""
    return lambda m: m.type is MessageType.Run_SetVelocity and m.linear == linear


class Rig:
    """Server + paced emulator at one poll rate, in Run, with server-side receipt stamps."""

    def __init__(self, written: list[tuple[float, Any]], url: str, app: Any) -> None:
        self.written = written
        self.url = url
        self.app = app
        self.received: dict[str, float] = {}
        self.emergency_received: list[float] = []
        hub = app.state.teleop
        handle = hub.handle

        def stamped_handle(client: str, text: str) -> str | None:
            self.received[text] = time.perf_counter()
            result: str | None = handle(client, text)
            return result

        hub.handle = stamped_handle
        controller = app.state.controller
        emergency = controller.emergency

        async def stamped_emergency(active: bool, source: str, **options: Any) -> Any:
            if active:
                self.emergency_received.append(time.perf_counter())
            return await emergency(active, source, **options)

        controller.emergency = stamped_emergency

    def socket(self) -> ClientConnection:
        """A teleop client that has read its first state message."""
        socket = connect(self.url.replace("http", "ws", 1) + "/ws/teleop", open_timeout=10,
                         max_queue=None)
        socket.recv(timeout=10)
        return socket

    @property
    def mark(self) -> int:
        """How many frames the link has written so far (take it just before sending)."""
        return len(self.written)

    def arrival(self, start: int, after: float, match: Callable[[Any], bool],
                timeout: float = 2.0) -> float:
        """perf_counter when the first frame after `after` matching was written to the port."""
        deadline = time.perf_counter() + timeout
        index = max(0, start - 2)
        while True:
            fresh = self.written[index:]
            for stamp, message in fresh:
                if stamp >= after and message is not None and match(message):
                    return stamp
            index += len(fresh)
            if time.perf_counter() > deadline:
                raise RuntimeError("bench: the frame was never written to the port")
            time.sleep(0.0005)


@contextmanager
def rig(poll_hz: float, *, board_process: bool = False, **overrides: Any) -> Iterator[Rig]:
    """The live rig at poll_hz, in Run mode, its serial port's writes stamped; overrides are
    more settings (an output to switch on); board_process: the emulator in a child process
    (`p3dx_web.demo.board.ChildBoard`) instead of a thread of this one."""
    written: list[tuple[float, Any]] = []
    original = FramedPort.__init__

    def stamped_init(self: FramedPort, port: Any, **kwargs: Any) -> None:
        original(self, port, **kwargs)
        write = self.port.write

        def stamped_write(data: bytes) -> Any:
            stamp = time.perf_counter()
            if len(data) == FRAME_SIZE:
                with contextlib.suppress(ProtocolError):
                    written.append((stamp, decode(data)))
            return write(data)

        self.port.write = stamped_write

    FramedPort.__init__ = stamped_init  # type: ignore[method-assign]
    try:
        board: Any
        if board_process:  # the board in a process of its own, as the demo runs it
            from p3dx_web.demo.board import ChildBoard

            board = contextlib.closing(ChildBoard(EmulatorConfig(watchdog_ms=600_000)))
        else:
            board = serve_pty(Emulator(EmulatorConfig(watchdog_ms=600_000)), baud=115200)
        with board as handle:
            values: dict[str, Any] = {
                "serial": handle.url, "viser": False, "poll_hz": poll_hz,
                "profile": DEMO_PROFILE_PATH, "command_timeout": 2.0,
                "max_linear_accel": 1e4, "max_angular_accel": 1e4,  # no ramp: one frame each
                "foxglove": False, **overrides,
            }
            with live_server(Settings(**values)) as (url, app):
                controller = app.state.controller
                wait_for(lambda: controller.link.ready and controller.mode.value == "config",
                         what="config mode")
                enter_run(url)
                wait_for(lambda: controller.mode.value == "run", what="run mode")
                yield Rig(written, url, app)
    finally:
        FramedPort.__init__ = original  # type: ignore[method-assign]


def command_latencies(r: Rig, count: int) -> tuple[list[float], list[float]]:
    """(from client send, from server receipt) → SetVelocity written to the port, seconds."""
    rng = random.Random(1)
    from_client, from_server = [], []
    with r.socket() as socket:
        for k in range(count):
            linear = 0.1 + 0.001 * (k % 100)
            text = json.dumps({"linear": linear, "angular": 0.0})
            wire = _f32(linear)
            mark, sent = r.mark, time.perf_counter()
            socket.send(text)
            arrived = r.arrival(mark, sent, _velocity_is(wire))
            from_client.append(arrived - sent)
            from_server.append(arrived - r.received.get(text, sent))
            time.sleep(rng.uniform(0.02, 0.05))  # a teleop page's rate, at a random phase
    return from_client, from_server


def estop_latencies(r: Rig, count: int) -> tuple[list[float], list[float], float]:
    """E-stop while a teleop client streams at 100 Hz: (from client, from server, link load)."""
    stop = threading.Event()

    def stream() -> None:
        with r.socket() as socket:
            k = 0
            while not stop.is_set():
                socket.send(json.dumps({"linear": 0.2 + 0.001 * (k % 50), "angular": 0.1}))
                k += 1
                time.sleep(0.01)

    streamer = threading.Thread(target=stream, name="bench-teleop-stream", daemon=True)
    streamer.start()
    rng = random.Random(2)
    from_client, from_server = [], []
    link = r.app.state.controller.link
    tx0, t0 = link.stats.tx_frames, time.perf_counter()
    try:
        with httpx.Client(base_url=r.url, timeout=10) as http:
            for _ in range(count):
                time.sleep(rng.uniform(0.05, 0.1))
                mark, sent = r.mark, time.perf_counter()
                http.post("/api/emergency", json={"active": True})  # a 504 still sent it
                arrived = r.arrival(mark, sent, lambda m: m.type is MessageType.Emergency_Begin)
                from_client.append(arrived - sent)
                from_server.append(arrived - (r.emergency_received or [sent])[-1])
                for _ in range(5):
                    if http.post("/api/emergency", json={"active": False}).is_success:
                        break
        load = (link.stats.tx_frames - tx0) / (time.perf_counter() - t0) / (1e3 / FRAME_MS / 2)
    finally:
        stop.set()
        streamer.join(timeout=5)
    return from_client, from_server, load


def _stats(label: str, values: list[float]) -> list[Row]:
    ms = [v * 1e3 for v in values]
    return [Row(f"{label} p50", percentile(ms, 50), "ms"),
            Row(f"{label} p99", percentile(ms, 99), "ms", f"max {max(ms):.2f}, n={len(ms)}")]


def run(quick: bool = False) -> list[Row]:
    """Item 4 of the issue; quick=True sends a handful of commands per rig."""
    count, rounds = (8, 1) if quick else (150, 2)
    rows: list[Row] = []
    measured: dict[float, tuple[list[float], list[float]]] = {20.0: ([], []), 100.0: ([], [])}
    for index in range(rounds):  # the rates take turns, so load drift hits both alike
        for hz in (20.0, 100.0):
            with rig(hz) as r:
                from_client, from_server = command_latencies(r, count)
                measured[hz][0].extend(from_client)
                measured[hz][1].extend(from_server)
                if hz == 100.0 and index == rounds - 1:
                    estop = estop_latencies(r, 3 if quick else 60)
    for hz in (20.0, 100.0):
        rows += _stats(f"teleop → wire at poll {hz:g} Hz, from server receipt", measured[hz][1])
        rows += _stats(f"teleop → wire at poll {hz:g} Hz, from client send", measured[hz][0])
    for q in (50, 99):
        slow, fast = (percentile(measured[hz][1], q) for hz in (20.0, 100.0))
        rows.append(Row(f"teleop p{q}: poll 100 Hz / poll 20 Hz", fast / slow, "ratio",
                        "should be ≈ 1 (independent of the poll rate)"))
    rows += _stats("e-stop → wire while busy, from server receipt", estop[1])
    rows += _stats("e-stop → wire while busy, from client POST", estop[0])
    rows.append(Row("link load during the e-stop test", estop[2], "fraction",
                     "exchanges / theoretical 140.5/s (poll 100 Hz + teleop 100 Hz)"))
    rows.append(Row("one frame on the wire at 115200 baud", FRAME_MS, "ms",
                    "an in-flight exchange can hold a command up to 2 × this"))
    return rows
