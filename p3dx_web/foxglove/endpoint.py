"""Starting Foxglove live with the app: the hub on the bus, the server on its port."""

from __future__ import annotations

import contextlib
from typing import Any

from p3dx_web.control.controller import RobotController
from p3dx_web.core.access import AccessPolicy
from p3dx_web.core.settings import Settings
from p3dx_web.core.websocket import WS_MAX_MESSAGE, WS_PING_INTERVAL, WS_PING_TIMEOUT
from p3dx_web.foxglove.hub import FoxgloveHub
from p3dx_web.foxglove.server import FoxgloveServer, bind, foxglove_app


async def start_foxglove(app: Any, settings: Settings, controller: RobotController,
                         stack: contextlib.AsyncExitStack) -> FoxgloveHub:
    """Register the hub as a bus listener and serve it; both stop with the stack."""
    policy = AccessPolicy.build(settings.token, settings.private, settings.allow_origin)
    sock = bind(settings.host, settings.foxglove_port)
    hub = FoxgloveHub(controller,
                      truth=app.state.demo.truth.world if app.state.demo is not None else None)
    server = FoxgloveServer(foxglove_app(hub, policy, control=settings.foxglove_control), sock,
                            ws_max_size=WS_MAX_MESSAGE, ping_interval=WS_PING_INTERVAL,
                            ping_timeout=WS_PING_TIMEOUT)
    controller.bus.add_listener(hub)
    stack.callback(controller.bus.remove_listener, hub)
    hub.start()
    await server.start()
    stack.push_async_callback(server.stop)
    shown = "[::]" if settings.host == "::" else settings.host
    app.state.foxglove = hub
    app.state.foxglove_url = f"ws://{shown}:{server.port}"
    return hub
