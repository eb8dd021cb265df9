"""Odometry fan-out: 1, 10 and 100 `/ws/odometry` clients of a `p3dx-web --demo` at 50 Hz.

The server is its own process, so its CPU time (from /proc) is the server's alone; the CPU
it spends with no client connected over an equal window is subtracted, leaving the cost of
fan-out. Delivery delay is the client's receipt time minus the message's `stamp` (taken on
the link thread when the status answer came in); both are the same machine's wall clock.
A stalled client completes the WebSocket handshake with a tiny receive buffer and never reads.
"""

from __future__ import annotations

import asyncio
import json
import socket
import time
from dataclasses import dataclass, field
from typing import Any
from urllib.parse import urlsplit

import httpx
from websockets.asyncio.client import connect

from .common import Row, per_call, percentile
from .rig import DemoProcess, enter_run, wait_for


@dataclass
class Tally:
    """What the clients saw while recording."""

    recording: bool = False
    delays: list[float] = field(default_factory=list)
    messages: int = 0


async def _client(url: str, tally: Tally, connected: asyncio.Event | None) -> None:
    async with connect(url, max_queue=None, open_timeout=30) as ws:
        if connected is not None:
            connected.set()
        async for text in ws:
            if tally.recording:
                tally.delays.append(time.time() - json.loads(text)["stamp"])
                tally.messages += 1


def stalled_client(base: str) -> socket.socket:
    """A client that upgrades to /ws/odometry and never reads again."""
    parts = urlsplit(base)
    sock = socket.socket()
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 2048)
    sock.connect((parts.hostname, parts.port))
    sock.sendall(
        f"GET /ws/odometry HTTP/1.1\r\nHost: {parts.netloc}\r\nUpgrade: websocket\r\n"
        "Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
        "Sec-WebSocket-Version: 13\r\n\r\n".encode()
    )
    reply = b""
    while b"\r\n\r\n" not in reply:
        chunk = sock.recv(1)
        if not chunk:
            raise RuntimeError("bench: the stalled client's upgrade was refused")
        reply += chunk
    if b" 101 " not in reply.split(b"\r\n", 1)[0]:
        raise RuntimeError(f"bench: upgrade answered {reply.splitlines()[0]!r}")
    return sock


async def measure(demo: DemoProcess, clients: int, seconds: float) -> tuple[Tally, float]:
    """clients connected, warmed up, then seconds recorded: (tally, server CPU s)."""
    url = demo.url.replace("http", "ws", 1) + "/ws/odometry"
    tally = Tally()
    events = [asyncio.Event() for _ in range(clients)]
    tasks = [asyncio.create_task(_client(url, tally, e)) for e in events]
    try:
        await asyncio.wait_for(asyncio.gather(*(e.wait() for e in events)), timeout=60)
        await asyncio.sleep(0.5)
        cpu0 = demo.cpu_seconds()
        tally.recording = True
        await asyncio.sleep(seconds)
        tally.recording = False
        cpu = demo.cpu_seconds() - cpu0
    finally:
        for task in tasks:
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
    return tally, cpu


def _idle_cpu(demo: DemoProcess, seconds: float) -> float:
    cpu0 = demo.cpu_seconds()
    time.sleep(seconds)
    return demo.cpu_seconds() - cpu0


def encode_rows(message: dict[str, Any]) -> list[Row]:
    """The one encode per message (shared by every client): json.dumps, and orjson if present."""
    json_s = per_call(lambda: json.dumps(message), number=2000)
    rows = [Row("odometry encode, json.dumps", json_s * 1e6, "µs",
                f"once per message for all clients: {json_s * 50:.5f} cores at 50 Hz")]
    try:
        import orjson
    except ImportError:
        return rows
    fast_s = per_call(lambda: orjson.dumps(message).decode(), number=2000)
    rows.append(Row("odometry encode, orjson / json.dumps", fast_s / json_s, "ratio",
                    f"{fast_s * 1e6:.2f} µs; saves {(json_s - fast_s) * 50:.5f} cores at 50 Hz"))
    return rows


def run(quick: bool = False) -> list[Row]:
    """Item 5 of the issue; quick=True records 0.5 s with 1 and 10 clients only."""
    seconds = 0.5 if quick else 5.0
    counts = (1, 10) if quick else (1, 10, 100)
    rows: list[Row] = []
    with DemoProcess(viser=False) as demo:
        base = demo.wait_ready()
        enter_run(base)
        wait_for(lambda: httpx.get(base + "/api/odometry", timeout=5).status_code == 200,
                 what="odometry")
        idle = _idle_cpu(demo, seconds)
        rows.append(Row("server CPU with no client (poll, emulator, link)", idle / seconds,
                        "cores"))
        for n in counts:
            tally, cpu = asyncio.run(measure(demo, n, seconds))
            rate = tally.messages / seconds
            extra = max(cpu - idle, 0.0)
            rows += [
                Row(f"{n} clients: messages delivered", rate / n, "msg/s per client",
                    "poll is 50 Hz"),
                Row(f"{n} clients: server CPU per client-message", extra / max(1, tally.messages)
                    * 1e6, "µs", f"above idle; {cpu / seconds:.2f} cores in all"),
                Row(f"{n} clients: delivery delay p50", percentile(tally.delays, 50) * 1e3, "ms"),
                Row(f"{n} clients: delivery delay p99", percentile(tally.delays, 99) * 1e3, "ms"),
            ]
            if n == 100:
                rows.append(Row("100 clients at 50 Hz: server CPU in all", cpu / seconds, "cores",
                                "idle included; target ≤ 0.3"))
        rows += encode_rows(httpx.get(base + "/api/odometry", timeout=5).json())
        before, _ = asyncio.run(measure(demo, 10, seconds))
        stalled = stalled_client(base)
        try:
            time.sleep(min(2.0, seconds))  # let its buffers fill
            hindered, _ = asyncio.run(measure(demo, 10, seconds))
            health = httpx.get(base + "/api/health", timeout=10).status_code
        finally:
            stalled.close()
        after, _ = asyncio.run(measure(demo, 10, seconds))
    plain_p99 = (percentile(before.delays, 99) + percentile(after.delays, 99)) / 2
    plain_messages = (before.messages + after.messages) / 2
    stalled_p99 = percentile(hindered.delays, 99)
    rows += [
        Row("10 clients + 1 stalled: delivery p99 / without it", stalled_p99 / plain_p99, "ratio",
            f"{stalled_p99 * 1e3:.2f} vs {plain_p99 * 1e3:.2f} ms (mean of runs before and after)"),
        Row("10 clients + 1 stalled: messages / without it",
            hindered.messages / max(1.0, plain_messages), "ratio",
            f"/api/health answered {health} meanwhile"),
    ]
    return rows
