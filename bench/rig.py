"""Rigs the benchmarks share: a live server in a thread, a demo process, child-process probes."""

from __future__ import annotations

import os
import re
import selectors
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Self

ROOT = Path(__file__).resolve().parents[1]
READY = re.compile(r"p3dx-web: dashboard at (http://127\.0\.0\.1:\d+/)")
CLI = "from p3dx_web.cli import main; raise SystemExit(main())"
CLOCK_TICKS = os.sysconf("SC_CLK_TCK")


def wait_for(predicate: Callable[[], Any], timeout: float = 10.0, what: str = "condition") -> Any:
    """Poll predicate until truthy; RuntimeError after timeout."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise RuntimeError(f"bench: timed out waiting for {what}")
        time.sleep(0.005)


@contextmanager
def live_server(settings: Any) -> Iterator[tuple[str, Any]]:
    """The real app under uvicorn on 127.0.0.1 (free port) in a thread; yields (url, app)."""
    from p3dx_web.serving import serve_in_thread

    with serve_in_thread(settings, thread_name="bench-uvicorn", host="127.0.0.1",
                         port=0) as served:
        yield served


def enter_run(base: str, attempts: int = 5) -> None:
    """POST /api/mode run until it succeeds (a loaded machine may miss one 50 ms timeout)."""
    import httpx

    answer = None
    for _ in range(attempts):
        answer = httpx.post(base + "/api/mode", json={"mode": "run"}, timeout=10)
        if answer.is_success:
            return
        time.sleep(0.2)
    raise RuntimeError(f"bench: could not enter Run: {answer.status_code if answer else '?'} "
                       f"{answer.text if answer else ''}")


def back_to_run(client: Any, attempts: int = 40) -> None:
    """Run mode again after a stall (the board's watchdog may have entered Emergency);
    client is an httpx.Client on the server."""
    for _ in range(attempts):
        state = client.get("/api/state").json()
        if state["mode"] == "run" and not state["link"]["stalled"]:
            return
        if state["mode"] == "emergency":
            client.post("/api/emergency", json={"active": False})
        else:
            client.post("/api/mode", json={"mode": "run"})
        time.sleep(0.25)
    raise RuntimeError("bench: the demo did not come back to Run")


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port: int = probe.getsockname()[1]
        return port


class ChildProcess:
    """A Python child process of the bench (stdout piped); ended by its PID."""

    def __init__(self, args: list[str]) -> None:
        self.started = time.perf_counter()
        self.process = subprocess.Popen([sys.executable, *args], stdout=subprocess.PIPE,
                                        text=True, cwd=ROOT)

    def cpu_seconds(self) -> float:
        """User + system CPU the process has used so far."""
        fields = Path(f"/proc/{self.process.pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / CLOCK_TICKS

    def memory_kib(self) -> dict[str, int]:
        """VmRSS and VmHWM (peak) in KiB."""
        found: dict[str, int] = {}
        for line in Path(f"/proc/{self.process.pid}/status").read_text().splitlines():
            key = line.split(":", 1)[0]
            if key in ("VmRSS", "VmHWM"):
                found[key] = int(line.split()[1])
        return found

    def close(self) -> None:
        """SIGTERM, then SIGKILL if it lingers; always reaped."""
        if self.process.poll() is None:
            os.kill(self.process.pid, signal.SIGTERM)
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.kill(self.process.pid, signal.SIGKILL)
        self.process.wait(timeout=10)
        if self.process.stdout is not None:
            self.process.stdout.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()


class DemoProcess(ChildProcess):
    """`p3dx-web --demo` as a child process on free ports (port 0: the server picks)."""

    def __init__(self, *extra: str, viser: bool = True, port: int = 0) -> None:
        args = ["-c", CLI, "--demo", "--port", str(port), *extra]
        args += ["--viser-port", str(free_port())] if viser else ["--no-viser"]
        super().__init__(args)
        self.url = ""

    def wait_ready(self, timeout: float = 60.0) -> str:
        """The dashboard URL from the ready line."""
        stdout = self.process.stdout
        assert stdout is not None
        with selectors.DefaultSelector() as selector:
            selector.register(stdout, selectors.EVENT_READ)
            if not selector.select(timeout):
                raise RuntimeError("bench: no ready line from p3dx-web --demo")
        match = READY.search(stdout.readline())
        if not match:
            raise RuntimeError("bench: p3dx-web --demo printed no dashboard URL")
        self.url = match.group(1).rstrip("/")
        return self.url
