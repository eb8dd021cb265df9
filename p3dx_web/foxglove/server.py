"""The Foxglove endpoint on its own port (`--foxglove-port`, 8765), behind the access layer.

A small ASGI app — one WebSocket route at `/`, wrapped in the same `AccessMiddleware` as the
API — served by a second uvicorn server on the API's event loop. Viewing follows the REST
read rules (`--private` needs the token); control is decided per connection (`session.py`).
"""

from __future__ import annotations

import asyncio
import contextlib
import socket
import uuid
from typing import Any

import uvicorn
from starlette.applications import Starlette
from starlette.routing import WebSocketRoute
from starlette.websockets import WebSocket, WebSocketDisconnect

from p3dx_web import __version__
from p3dx_web.core.access import AccessMiddleware, AccessPolicy, presented_token
from p3dx_web.core.addresses import PortInUse
from p3dx_web.foxglove import services, wsproto
from p3dx_web.foxglove.hub import FoxgloveHub
from p3dx_web.foxglove.session import FoxgloveSession

SEND_TIMEOUT = 5.0
"""s a send may stay blocked (the client stopped reading) before the client is dropped."""


def may_control(websocket: WebSocket, policy: AccessPolicy, control_enabled: bool) -> bool:
    """Whether this connection may drive, call services and set parameters."""
    headers = {k.lower(): v for k, v in websocket.headers.items()}
    return (control_enabled
            and policy.origin_allowed(headers.get("origin"), headers.get("host"))
            and policy.token_matches(presented_token(websocket.scope, headers)))


async def foxglove_endpoint(websocket: WebSocket) -> None:
    """One Foxglove client: server info, channels, then its subscriptions and commands."""
    state = websocket.app.state
    hub: FoxgloveHub = state.hub
    if wsproto.SUBPROTOCOL not in websocket.scope.get("subprotocols", []):
        await websocket.close(code=1002, reason=f"needs subprotocol {wsproto.SUBPROTOCOL}")
        return
    control = may_control(websocket, state.policy, state.control)
    await websocket.accept(subprotocol=wsproto.SUBPROTOCOL)
    session = FoxgloveSession(hub, may_control=control,
                              command_timeout=hub.controller.settings.command_timeout)
    capabilities = ["parameters", *(["clientPublish", "services"] if control else [])]
    session.send_text(wsproto.server_info(
        "p3dx-web", capabilities, ["json"] if control else [],
        {"version": __version__, "control": str(control).lower(),
         "twist_topic": "/cmd_vel"}, uuid.uuid4().hex))
    session.send_text(wsproto.text("advertise", channels=[c.advertisement()
                                                          for c in hub.channels]))
    if control:
        session.send_text(services.advertise_services())
    hub.join(session)
    sender = asyncio.create_task(_send_all(websocket, session))
    try:
        while True:
            message = await websocket.receive()
            if message["type"] == "websocket.disconnect":
                break
            if message.get("text") is not None:
                await session.handle_text(message["text"])
            elif message.get("bytes") is not None:
                await session.handle_binary(message["bytes"])
    except (WebSocketDisconnect, RuntimeError):
        pass
    finally:
        hub.leave(session)
        session.close()
        sender.cancel()
        with contextlib.suppress(asyncio.CancelledError, Exception):
            await sender


async def _send_all(websocket: WebSocket, session: FoxgloveSession) -> None:
    while True:
        message = await session.next_outgoing()
        if message is None:
            return
        async with asyncio.timeout(SEND_TIMEOUT):
            if isinstance(message, bytes):
                await websocket.send_bytes(message)
            else:
                await websocket.send_text(message)


def foxglove_app(hub: FoxgloveHub, policy: AccessPolicy, *, control: bool) -> Any:
    """The ASGI app the Foxglove port serves."""
    app = Starlette(routes=[WebSocketRoute("/", foxglove_endpoint)])
    app.state.hub = hub
    app.state.policy = policy
    app.state.control = control
    return AccessMiddleware(app, policy)


def bind(host: str, port: int) -> socket.socket:
    """A listening socket on (host, port); PortInUse names the flag to change."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host.strip("[]"), port))
    except OSError:
        sock.close()
        raise PortInUse(host, port, "--foxglove-port (or --no-foxglove)") from None
    sock.listen(16)
    sock.setblocking(False)
    return sock


class FoxgloveServer:
    """The second uvicorn server, started and stopped on the running loop."""

    def __init__(self, asgi: Any, sock: socket.socket, *, ws_max_size: int,
                 ping_interval: float, ping_timeout: float) -> None:
        config = uvicorn.Config(asgi, log_level="warning", lifespan="off",
                                ws_max_size=ws_max_size, ws_ping_interval=ping_interval,
                                ws_ping_timeout=ping_timeout)
        self._server = uvicorn.Server(config)
        self._sock = sock
        self._task: asyncio.Task[None] | None = None

    @property
    def port(self) -> int:
        """The port it listens on."""
        port: int = self._sock.getsockname()[1]
        return port

    async def start(self) -> None:
        """Serve until stop() (uvicorn's serve() without its signal capture: the API's own
        server handles Ctrl-C)."""
        self._task = asyncio.get_running_loop().create_task(
            self._server._serve(sockets=[self._sock]))
        while not self._server.started and not self._task.done():
            await asyncio.sleep(0.01)

    async def stop(self) -> None:
        """Close every connection and stop listening."""
        self._server.should_exit = True
        if self._task is not None:
            with contextlib.suppress(Exception):
                await asyncio.wait_for(self._task, 5.0)
        self._sock.close()
