"""Helpers for the browser tests: free ports, polling, and a client for the demo server."""

from __future__ import annotations

import math
import socket
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx
import pytest

REPO = Path(__file__).resolve().parents[2]


def free_port() -> int:
    """A TCP port on loopback that is free right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def wait_until(predicate: Callable[[], Any], timeout: float = 15.0, what: str = "") -> Any:
    """Poll predicate until it returns something truthy; fail with `what` after timeout."""
    deadline = time.monotonic() + timeout
    last: Any = None
    while time.monotonic() < deadline:
        last = predicate()
        if last:
            return last
        time.sleep(0.05)
    pytest.fail(f"timed out after {timeout} s waiting for {what or predicate} (last: {last!r})")


class Server:
    """The running demo server: its base URL and a small HTTP client for checks from Python."""

    def __init__(self, base_url: str) -> None:
        self.base_url = base_url
        self.http = httpx.Client(base_url=base_url, timeout=10.0)

    def get(self, path: str) -> Any:
        """GET a JSON document (asserting 200)."""
        response = self.http.get(path)
        assert response.status_code == 200, (path, response.status_code, response.text)
        return response.json()

    def post(self, path: str, body: dict[str, Any]) -> httpx.Response:
        """POST JSON and return the response."""
        return self.http.post(path, json=body)

    def state(self) -> dict[str, Any]:
        """GET /api/state."""
        return dict(self.get("/api/state"))

    def pose(self) -> tuple[float, float, float]:
        """The odometry pose (x, y, θ) from GET /api/odometry."""
        pose = self.get("/api/odometry")["pose"]
        return float(pose["x"]), float(pose["y"]), float(pose["theta"])

    def commanded_linear(self) -> float:
        """The linear velocity the server last put on the wire."""
        return float(self.state()["command"]["linear"])

    def is_stopped(self) -> bool:
        """True when the command on the wire is zero in both axes."""
        command = self.state()["command"]
        return math.isclose(command["linear"], 0.0) and math.isclose(command["angular"], 0.0)
