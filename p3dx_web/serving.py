"""Running the server: uvicorn settings in one place, and the server on a thread of this process."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import uvicorn
from fastapi import FastAPI

from p3dx_web.app import create_app
from p3dx_web.core.settings import Settings
from p3dx_web.core.websocket import WS_MAX_MESSAGE, WS_PING_INTERVAL, WS_PING_TIMEOUT


def uvicorn_config(app: FastAPI, settings: Settings, **overrides: Any) -> uvicorn.Config:
    """The uvicorn configuration every way of serving uses; overrides win."""
    options: dict[str, Any] = {
        "host": settings.host, "port": settings.port, "log_level": "warning", "lifespan": "on",
        "ws_max_size": WS_MAX_MESSAGE, "ws_ping_interval": WS_PING_INTERVAL,
        "ws_ping_timeout": WS_PING_TIMEOUT, "ws_per_message_deflate": False,
    }
    options.update(overrides)
    return uvicorn.Config(app, **options)


def bound_port(server: uvicorn.Server) -> int:
    """The port a started server listens on (the real one when 0 was asked)."""
    port: int = server.servers[0].sockets[0].getsockname()[1]
    return port


@contextmanager
def serve_in_thread(settings: Settings, *, thread_name: str = "p3dx-uvicorn",
                    start_timeout: float = 30.0, **overrides: Any) -> Iterator[tuple[str, FastAPI]]:
    """The real app under uvicorn on a thread (tests, benchmarks); yields (base URL, app)."""
    app = create_app(settings)
    server = uvicorn.Server(uvicorn_config(app, settings, **overrides))
    thread = threading.Thread(target=server.run, name=thread_name, daemon=True)
    thread.start()
    try:
        deadline = time.monotonic() + start_timeout
        while not server.started:
            if not thread.is_alive() or time.monotonic() > deadline:
                raise RuntimeError("uvicorn did not start")
            time.sleep(0.01)
        host = overrides.get("host", settings.host)
        yield f"http://{host}:{bound_port(server)}", app
    finally:
        server.should_exit = True
        thread.join(timeout=10.0)
