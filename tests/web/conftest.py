"""Fixtures for the server tests: a real emulator behind a real pty, and the app driving it."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import pytest
from fastapi.testclient import TestClient

from emulator import DEMO_PROFILE_PATH, Emulator, EmulatorConfig
from emulator.transport import EmulatorHandle, serve_pty
from p3dx_web.app import create_app
from p3dx_web.control.controller import RobotController
from p3dx_web.core.settings import Settings
from p3dx_web.serving import serve_in_thread
from protocol import MessageType
from tests.waiting import wait_for

__all__ = ["wait_for"]  # re-exported: the web and reliability tests import it from here

BASE_URL = "http://127.0.0.1:8000"


def sent(board: EmulatorHandle, kind: MessageType) -> list[Any]:
    """Every decoded message of type kind the board has received so far."""
    with board.lock:
        frames = list(board.emulator.received)
    return [f.message for f in frames if f.message is not None and f.message.type is kind]


def received_types(board: EmulatorHandle) -> list[MessageType]:
    """The type of every decoded frame the board received, in order."""
    with board.lock:
        frames = list(board.emulator.received)
    return [f.message.type for f in frames if f.message is not None]


@pytest.fixture
def board() -> Iterator[EmulatorHandle]:
    """The emulated board behind a real pty (a short watchdog keeps the tests quick)."""
    handle = serve_pty(Emulator(EmulatorConfig(watchdog_ms=500)))
    yield handle
    handle.close()


def server_settings(board: EmulatorHandle, **overrides: Any) -> Settings:
    """Settings for a server on board's pty, with the demo profile, no viser, no Foxglove."""
    values: dict[str, Any] = {"serial": board.url, "viser": False, "foxglove": False,
                              "profile": DEMO_PROFILE_PATH}
    values.update(overrides)
    return Settings(**values)


@contextmanager
def running_client(settings: Settings) -> Iterator[TestClient]:
    """The app with its lifespan running, once the link is up and the mode known."""
    with TestClient(create_app(settings), base_url=BASE_URL) as client:
        controller: RobotController = client.app.state.controller  # type: ignore[attr-defined]
        wait_for(lambda: controller.link.ready and controller.mode.value != "unknown"
                 and not (controller.mode.value == "config"
                          and controller.model.profile_pending),
                 timeout=15.0, what="link up, mode known, the profile pushed if in Config")
        yield client


@pytest.fixture
def client(board: EmulatorHandle) -> Iterator[TestClient]:
    """A running app on the board, in Config mode with the demo profile pushed."""
    with running_client(server_settings(board)) as test_client:
        yield test_client


def controller_of(client: TestClient) -> RobotController:
    """The app's robot controller."""
    controller: RobotController = client.app.state.controller  # type: ignore[attr-defined]
    return controller


@contextmanager
def live_server(settings: Settings, **uvicorn_options: Any) -> Iterator[str]:
    """A real uvicorn on 127.0.0.1, a free port, in a thread; yields its base URL."""
    options = {"host": "127.0.0.1", "port": 0, **uvicorn_options}
    with serve_in_thread(settings, thread_name="test-uvicorn", **options) as (url, _app):
        yield url


OWNED_THREADS = frozenset({"p3dx-link", "p3dx-emulator", "test-uvicorn"})


@pytest.fixture(autouse=True)
def no_leaked_threads() -> Iterator[None]:
    """Every link, emulator and server thread a test starts is gone when it ends."""
    before = set(threading.enumerate())
    yield
    leaked = [t.name for t in threading.enumerate()
              if t not in before and t.name in OWNED_THREADS and t.is_alive()]
    assert leaked == []
