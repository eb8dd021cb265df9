"""Load on a running server: WebSocket odometry viewers plus concurrent REST clients.

`run_load(base_url, ...)` returns the figures: REST latencies and errors, and per viewer the
messages received, their rate and any gap in `seq` (a message lost for a client that reads).
"""

from __future__ import annotations

import asyncio
import json
import time
from dataclasses import dataclass, field

import httpx
import websockets

REST_PATHS = ("/api/state", "/api/odometry", "/api/health", "/api/info")


@dataclass
class LoadResult:
    """What the clients saw."""

    seconds: float
    rest_latencies: list[float] = field(default_factory=list)
    rest_errors: list[str] = field(default_factory=list)
    viewer_counts: list[int] = field(default_factory=list)
    viewer_gaps: list[int] = field(default_factory=list)
    viewer_errors: list[str] = field(default_factory=list)

    def rest_percentile(self, fraction: float) -> float:
        """The REST latency (s) below which fraction of requests finished."""
        ordered = sorted(self.rest_latencies)
        return ordered[min(len(ordered) - 1, int(fraction * len(ordered)))] if ordered else 0.0

    @property
    def odometry_hz(self) -> float:
        """The slowest viewer's message rate."""
        return min(self.viewer_counts) / self.seconds if self.viewer_counts else 0.0

    def summary(self) -> str:
        """One line of figures."""
        return (f"{len(self.viewer_counts)} viewers, {len(self.rest_latencies)} REST requests "
                f"({len(self.rest_latencies) / self.seconds:.0f}/s) in {self.seconds:.0f} s: "
                f"REST p50 {self.rest_percentile(0.5) * 1000:.1f} ms, "
                f"p99 {self.rest_percentile(0.99) * 1000:.1f} ms, errors {len(self.rest_errors)}; "
                f"odometry slowest viewer {self.odometry_hz:.1f} Hz, seq gaps "
                f"{sum(self.viewer_gaps)}, viewer errors {len(self.viewer_errors)}")


async def _viewer(url: str, end: float, result: LoadResult) -> None:
    count, gaps, last = 0, 0, None
    try:
        async with websockets.connect(url, open_timeout=10, max_queue=None) as socket:
            while (left := end - time.monotonic()) > 0:
                try:
                    raw = await asyncio.wait_for(socket.recv(), timeout=left)
                except TimeoutError:
                    break
                seq = json.loads(raw)["seq"]
                if last is not None and seq != last + 1:
                    gaps += seq - last - 1
                last, count = seq, count + 1
    except Exception as exc:  # every failure is a figure, not a crash of the run
        result.viewer_errors.append(repr(exc))
    result.viewer_counts.append(count)
    result.viewer_gaps.append(gaps)


async def _rest_client(client: httpx.AsyncClient, index: int, end: float, think: float,
                       result: LoadResult) -> None:
    turn = index
    while time.monotonic() < end:
        path = REST_PATHS[turn % len(REST_PATHS)]
        turn += 1
        start = time.monotonic()
        try:
            response = await client.get(path)
            if response.status_code != 200:
                result.rest_errors.append(f"{path}: {response.status_code}")
        except httpx.HTTPError as exc:
            result.rest_errors.append(f"{path}: {exc!r}")
        result.rest_latencies.append(time.monotonic() - start)
        await asyncio.sleep(think)


async def _run(base_url: str, seconds: float, viewers: int, rest_clients: int,
               think: float) -> LoadResult:
    result = LoadResult(seconds)
    ws_url = base_url.replace("http", "ws", 1) + "/ws/odometry"
    limits = httpx.Limits(max_connections=rest_clients)
    async with httpx.AsyncClient(base_url=base_url, timeout=10.0, limits=limits) as client:
        end = time.monotonic() + seconds
        await asyncio.gather(
            *(_viewer(ws_url, end, result) for _ in range(viewers)),
            *(_rest_client(client, i, end, think, result) for i in range(rest_clients)),
        )
    return result


def run_load(base_url: str, *, seconds: float, viewers: int = 20, rest_clients: int = 50,
             think: float = 0.05) -> LoadResult:
    """Run the load for seconds against base_url (each REST client pauses think s between)."""
    return asyncio.run(_run(base_url, seconds, viewers, rest_clients, think))
