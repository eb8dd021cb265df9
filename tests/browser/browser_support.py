"""Helpers for the browser tests: free ports, polling, and a client for the demo server."""

from __future__ import annotations

import contextlib
import math
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from tests.waiting import wait_for

REPO = Path(__file__).resolve().parents[2]
SERVER_START_TIMEOUT_S = 45.0


def free_port() -> int:
    """A TCP port on loopback that is free right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def wait_until(predicate: Callable[[], Any], timeout: float = 15.0, what: str = "") -> Any:
    """`tests.waiting.wait_for` with the longer default a browser needs."""
    return wait_for(predicate, timeout, what or str(predicate), interval=0.05)


class Server:
    """The running demo server: its base URL and a small HTTP client for checks from Python."""

    def __init__(self, base_url: str, token: str | None = None) -> None:
        self.base_url = base_url
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        self.http = httpx.Client(base_url=base_url, timeout=10.0, headers=headers)

    def healthy(self) -> bool:
        """True once GET /api/health answers 200."""
        try:
            return self.http.get("/api/health").status_code == 200
        except httpx.HTTPError:
            return False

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


@contextlib.contextmanager
def demo_server(*extra_args: str, token: str | None = None,
                wiretap: Path | None = None) -> Iterator[Server]:
    """Run `p3dx_web.cli --demo` on free loopback ports for the block; then SIGINT it by PID.

    With wiretap, the server runs under `bench.wiretap` and stamps its serial writes there."""
    port, viser_port = free_port(), free_port()
    command = [sys.executable, "-c", "import sys; from p3dx_web.cli import main; sys.exit(main())"]
    if wiretap is not None:
        command = [sys.executable, "-m", "bench.wiretap", str(wiretap)]
    command += ["--demo", "--host", "127.0.0.1", "--port", str(port)]
    command += ["--viser-port", str(viser_port), *extra_args]
    with tempfile.TemporaryFile() as log:
        process = subprocess.Popen(
            command, cwd=REPO, stdout=log, stderr=subprocess.STDOUT, start_new_session=True
        )
        running = Server(f"http://127.0.0.1:{port}", token=token)
        try:
            deadline = time.monotonic() + SERVER_START_TIMEOUT_S
            while not running.healthy():
                if process.poll() is not None:
                    log.seek(0)
                    output = log.read().decode(errors="replace")[-2000:]
                    pytest.fail(f"server exited with {process.returncode}: {output}")
                if time.monotonic() > deadline:
                    pytest.fail(f"no /api/health within {SERVER_START_TIMEOUT_S} s")
                time.sleep(0.1)
            # The demo pushes its profile once the link is up; only then may a test change mode.
            wait_until(lambda: running.state()["link"]["connected"], 20, "the link to the emulator")
            wait_until(lambda: running.state()["mode"] == "config", 20, "the profile pushed")
            yield running
        finally:
            running.http.close()
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
                try:
                    process.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    process.kill()
                    process.wait(timeout=5)
