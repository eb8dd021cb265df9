"""ROS 2 fixtures: a server with `--ros2` on the emulator, and a plain rclpy probe process.

Both run on a ROS_DOMAIN_ID of their own (from the test process's pid), discovery on this
host only, so parallel runs and other graphs on the machine never meet. Module-scoped: one
DDS discovery per module (it can take seconds on a loaded machine).
"""

from __future__ import annotations

import itertools
import json
import os
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from emulator import Emulator, EmulatorConfig
from emulator.transport import EmulatorHandle, serve_pty
from p3dx_web.control.controller import RobotController
from tests.waiting import wait_for
from tests.web.conftest import running_client, server_settings

PROBE = Path(__file__).with_name("ros_probe.py")
PROBE_TIMEOUT = 120.0
"""s for one probe request: its own waits are 60 s (discovery), this only catches a hang."""
_domains = itertools.count()


def free_domain() -> int:
    """A ROS_DOMAIN_ID for one module of one test run (0..101 avoids the well-known ones)."""
    return 1 + (os.getpid() * 7 + next(_domains)) % 100


class RosProbe:
    """The probe process: send a request, read its one-line answer."""

    def __init__(self, domain: int) -> None:
        env = {**os.environ, "ROS_DOMAIN_ID": str(domain),
               "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
        self.process = subprocess.Popen([sys.executable, str(PROBE)], stdin=subprocess.PIPE,
                                        stdout=subprocess.PIPE, text=True, env=env)
        assert json.loads(self._line()) == {"ready": True}

    def _line(self) -> str:
        assert self.process.stdout is not None
        line = self.process.stdout.readline()
        assert line, "the probe process died"
        return line

    def ask(self, op: str, **fields: Any) -> dict[str, Any]:
        """One request to the probe and its answer."""
        assert self.process.stdin is not None
        self.process.stdin.write(json.dumps({"op": op, **fields}) + "\n")
        self.process.stdin.flush()
        answer: dict[str, Any] = json.loads(self._line())
        return answer

    def close(self) -> None:
        """Close its stdin (it exits), kill it if it does not."""
        assert self.process.stdin is not None
        self.process.stdin.close()
        try:
            self.process.wait(10)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()


@pytest.fixture(scope="module")
def domain() -> int:
    """This module's ROS_DOMAIN_ID."""
    return free_domain()


@pytest.fixture(scope="module")
def ros_board(request: pytest.FixtureRequest) -> Iterator[EmulatorHandle]:
    """The emulated board behind a real pty (the module's BOARD_FIRMWARE, stock by default)."""
    firmware = getattr(request.module, "BOARD_FIRMWARE", "stock")
    handle = serve_pty(Emulator(EmulatorConfig(watchdog_ms=2000, firmware=firmware)))
    yield handle
    handle.close()


@pytest.fixture(scope="module")
def ros_client(request: pytest.FixtureRequest, ros_board: EmulatorHandle,
               domain: int) -> Iterator[TestClient]:
    """The server with --ros2 on ros_board (and the module's SERVER_SETTINGS), node up."""
    extra = getattr(request.module, "SERVER_SETTINGS", {})
    settings = server_settings(ros_board, ros2=True, ros2_domain_id=domain, **extra)
    with running_client(settings) as client:
        bridge = client.app.state.ros2  # type: ignore[attr-defined]
        wait_for(bridge.ready.is_set, timeout=60.0, what="the ROS 2 node up")
        yield client
    # the node's process ended with the server (cleanly, unless a test killed it)
    assert bridge.process.returncode in (0, -signal.SIGKILL)


@pytest.fixture(scope="module")
def probe(ros_client: TestClient, domain: int) -> Iterator[RosProbe]:
    """A plain rclpy node in another process on the server's domain."""
    process = RosProbe(domain)
    yield process
    process.close()


def controller_of(client: TestClient) -> RobotController:
    """The app's robot controller."""
    controller: RobotController = client.app.state.controller  # type: ignore[attr-defined]
    return controller


def to_run(client: TestClient) -> None:
    """Put the robot in Run (from Config), once."""
    controller = controller_of(client)
    if controller.mode.value != "run":
        assert client.post("/api/mode", json={"mode": "run"}).status_code == 200
    wait_for(lambda: controller.mode.value == "run", what="Run mode")
