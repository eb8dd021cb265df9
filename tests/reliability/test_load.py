"""Load: 20 odometry viewers + 50 REST clients against the demo; a viewer that stops reading."""

from __future__ import annotations

import json
import socket
import time

import httpx
import pytest
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

from emulator.transport import EmulatorHandle
from tests.browser.browser_support import demo_server
from tests.reliability.load import run_load
from tests.web.conftest import live_server, server_settings, wait_for

SHORT_LOAD_S = 4.0
EVEN_SHARE = 0.8
"""Every viewer gets nearly as many messages as the best-served one (they connect in turn)."""


@pytest.mark.slow
def test_viewers_and_rest_clients_under_load_see_no_error_and_no_gap() -> None:
    with demo_server("--no-viser") as server:
        assert server.post("/api/mode", {"mode": "run"}).status_code == 200
        unloaded = run_load(server.base_url, seconds=1.5, viewers=1, rest_clients=0)
        loaded = run_load(server.base_url, seconds=SHORT_LOAD_S)
        link = server.state()["link"]
    print(f"\nunloaded {unloaded.odometry_hz:.1f} Hz; loaded: {loaded.summary()}")
    assert loaded.rest_errors == [] and loaded.viewer_errors == []
    assert len(loaded.viewer_counts) == 20 and len(loaded.rest_latencies) > 50
    assert sum(loaded.viewer_gaps) == 0  # a viewer that reads loses nothing
    # The fan-out keeps every viewer at the rate the link produces; how fast the link polls on
    # a CPU shared with the load itself is a figure (load_30s.py), not a pass/fail bound.
    assert min(loaded.viewer_counts) >= EVEN_SHARE * max(loaded.viewer_counts) > 0
    assert link["connected"] is True and link["stalled"] is False


def small_window_socket(address: tuple[str, int]) -> socket.socket:
    """A TCP socket with a tiny receive buffer, like a phone on a bad network."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 2048)
    sock.connect(address)
    return sock


def test_viewer_that_stops_reading_is_dropped_and_others_see_no_gap(
    pty_board: EmulatorHandle,
) -> None:
    # A viewer that stops reading stops answering pings too; uvicorn's keepalive (20 s + 20 s
    # by default) drops it even while the kernel still buffers for it, and a send that stays
    # blocked is dropped after SLOW_CLIENT_TIMEOUT. Short pings keep the test short.
    options = {"ws_ping_interval": 0.5, "ws_ping_timeout": 1.0}
    with live_server(server_settings(pty_board), **options) as url:
        wait_for(lambda: httpx.get(url + "/api/state").json()["mode"] == "config", what="up")
        assert httpx.post(url + "/api/mode", json={"mode": "run"}).status_code == 200
        host, port = url.removeprefix("http://").split(":")
        ws_url = url.replace("http", "ws", 1) + "/ws/odometry"
        stalled = connect(ws_url, sock=small_window_socket((host, int(port))), max_queue=4)
        with connect(ws_url, max_queue=None) as reader:
            seqs: list[int] = []
            deadline = time.monotonic() + 60.0
            dropped = False
            while not dropped and time.monotonic() < deadline:
                seqs.append(json.loads(reader.recv(timeout=5))["seq"])
                if len(seqs) % 25 == 0:
                    dropped = httpx.get(url + "/api/state").json()["odometry_clients"] == 1
        with pytest.raises(ConnectionClosed):  # what was buffered, then the end
            while True:
                stalled.recv(timeout=10)
        stalled.close()
    assert dropped, "the stalled viewer was never dropped"
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))  # the reader lost nothing

