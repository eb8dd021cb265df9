"""`create_app(settings)`: the FastAPI app; its lifespan owns emulator (demo), link, viser."""

from __future__ import annotations

import asyncio
import contextlib
import importlib.util
import io
import logging
import sys
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Any

from fastapi import APIRouter, FastAPI
from fastapi.responses import JSONResponse
from fastapi.routing import APIRoute
from fastapi.staticfiles import StaticFiles

from p3dx_web import __version__
from p3dx_web.api.deps import EXCEPTION_HANDLERS
from p3dx_web.api.docs import API_DESCRIPTION, TAGS, install_docs
from p3dx_web.api.routers import (
    calibration,
    config,
    control,
    demo,
    motion,
    odometry,
    recording,
    replay,
    state,
)
from p3dx_web.api.ws import OdometryFanout, TeleopHub
from p3dx_web.api.ws import router as ws_router
from p3dx_web.calibration.wiring import make_calibration
from p3dx_web.control.controller import RobotController
from p3dx_web.control.profile import (
    DEMO_PROFILE_PATH,
    check_demo_profile,
    load_emulator_values,
    load_error_model,
    load_requests,
)
from p3dx_web.core.access import AccessMiddleware, AccessPolicy
from p3dx_web.core.addresses import PortInUse
from p3dx_web.core.settings import Settings
from p3dx_web.link.robot_link import RobotLink
from p3dx_web.motion.runner import MotionRunner
from p3dx_web.odometry.host import HostOdometry, repeats_counts
from p3dx_web.odometry.keeper import OdometryKeeper, stale_after
from p3dx_web.safety.model import BoardModel
from p3dx_web.scene.listener import SceneListener
from protocol import DEFAULT_ROBOT

log = logging.getLogger(__name__)
SWITCH_INTERVAL = 0.0005
"""s: with Python's default 5 ms GIL switch interval a busy server starves the link's thread:
each output's thread (scene, recorder, Foxglove, ROS 2) can hold the interpreter for 5 ms
while a teleop frame waits to go out (teleop → wire p99 with every output on: 12.8 ms at
5 ms, 9.1 ms at 0.5 ms; with `demo_in_process` the emulator starved too: 20 exchanges/s
instead of 44)."""
DEMO_TRANSACTION_TIMEOUT = 0.1
"""s: the demo's board is a process on the same (possibly busy) machine, so its answers can
be late where a board's are not; the demo waits longer before calling an exchange lost."""


def static_dir() -> Path | None:
    """The page: `p3dx_web/static` in a wheel, else the repository's `static/`."""
    for candidate in (Path(__file__).with_name("static"), Path(__file__).parent.parent / "static"):
        if candidate.is_dir():
            return candidate
    return None


def install_access(app: FastAPI, settings: Settings) -> None:
    """The access seam (issue 6): every middleware is added here and nowhere else.

    `AccessMiddleware` checks token, Origin and Host on HTTP requests and WebSocket
    upgrades, before any handler runs.
    """
    policy = AccessPolicy.build(settings.token, settings.private, settings.allow_origin)
    if settings.replay is not None:  # inside the access check: 409 only for allowed callers
        from p3dx_web.api.routers.replay import ReplayGuard

        app.add_middleware(ReplayGuard)
    app.add_middleware(AccessMiddleware, policy=policy)


def create_app(settings: Settings) -> FastAPI:
    """Build the app; nothing live exists until the lifespan starts."""

    @contextlib.asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        async with contextlib.AsyncExitStack() as stack:
            await _start(app, settings, stack)
            yield

    app = FastAPI(title="p3dx-web", version=__version__, lifespan=lifespan,
                  description=API_DESCRIPTION, openapi_tags=TAGS, docs_url=None, redoc_url=None)
    app.state.settings = settings
    app.state.startup_error = None
    for exc_type, handler in EXCEPTION_HANDLERS.items():
        app.add_exception_handler(exc_type, handler)
    install_access(app, settings)
    app.include_router(state.router)
    app.include_router(config.router)
    app.include_router(control.router)
    app.include_router(odometry.router)
    app.include_router(demo.router)
    app.include_router(recording.router)
    app.include_router(replay.router)
    app.include_router(motion.router)
    app.include_router(calibration.router)
    app.include_router(ws_router)
    install_docs(app)
    install_method_not_allowed(app, [state.router, config.router, control.router])
    page = static_dir()
    if page is not None:
        app.mount("/", StaticFiles(directory=page, html=True), name="static")
    return app


HTTP_METHODS = ("GET", "POST", "PUT", "PATCH", "DELETE")


def install_method_not_allowed(app: FastAPI, routers: list[APIRouter]) -> None:
    """405 with `Allow` for a known path asked with another method (the page's mount at `/`
    would otherwise answer 404 for, say, GET /api/mode)."""
    allowed: dict[str, set[str]] = {}
    for router in routers:
        for route in router.routes:
            if isinstance(route, APIRoute) and route.methods:
                allowed.setdefault(route.path, set()).update(route.methods)
    for path, methods in allowed.items():
        others = [m for m in HTTP_METHODS if m not in methods]
        if others:
            app.add_api_route(path, _not_allowed(sorted(methods)), methods=others,
                              include_in_schema=False)


def _not_allowed(methods: list[str]) -> Any:
    allow = ", ".join(methods)

    async def not_allowed() -> JSONResponse:
        return JSONResponse({"detail": f"method not allowed here; use {allow}"},
                            status_code=405, headers={"Allow": allow})
    return not_allowed


async def _start(app: FastAPI, settings: Settings, stack: contextlib.AsyncExitStack) -> None:
    """Start emulator (demo), link, controller, viser; register their stops in reverse."""
    interval = sys.getswitchinterval()
    sys.setswitchinterval(min(interval, SWITCH_INTERVAL))
    stack.callback(sys.setswitchinterval, interval)
    url = settings.serial
    profile_path = settings.profile or (DEMO_PROFILE_PATH if settings.demo else None)
    profile = load_requests(profile_path) if profile_path else []
    app.state.emulator = None
    app.state.demo = None
    app.state.replay = None
    if settings.replay is not None:
        await _start_replay(app, settings, stack)
        return
    timeout = settings.transaction_timeout
    control_hz, repeated_counts = settings.control_hz, settings.counts_repeat
    if settings.demo:
        from emulator import EmulatorConfig
        from p3dx_web.demo.board import ThreadBoard, start_board

        timeout = max(timeout, DEMO_TRANSACTION_TIMEOUT)
        # The demo's board runs the firmware the server is told about (stock by default), with
        # the physics of --demo-profile if given.
        if settings.demo_profile:
            check_demo_profile(settings.demo_profile)
        values = load_emulator_values(settings.demo_profile) if settings.demo_profile else {}
        physics = EmulatorConfig.from_mapping({**values, "firmware": settings.firmware})
        control_hz = physics.control_hz  # the demo knows its board's rate exactly
        repeated_counts = repeats_counts(physics)
        board = await asyncio.to_thread(start_board, physics,
                                        in_process=settings.demo_in_process)
        stack.callback(board.close)
        app.state.demo = board
        if isinstance(board, ThreadBoard):
            app.state.emulator = board.handle  # for tests that reach into the firmware
        url = board.url
    link = RobotLink(url, BoardModel(profile), poll_hz=settings.poll_hz, crc=settings.crc,
                     transaction_timeout=timeout)
    host_odometry = HostOdometry(DEFAULT_ROBOT, control_hz=control_hz,
                                 repeated_counts=repeated_counts,
                                 errors=load_error_model(profile_path))
    controller = RobotController(settings, link, asyncio.get_running_loop(), odometry=host_odometry)
    app.state.controller = controller
    stack.callback(controller.bus.stop)  # outputs stop after the link (registered later)
    app.state.odometry_fanout = OdometryFanout()
    app.state.teleop = TeleopHub(controller)
    controller.bus.add_listener(app.state.odometry_fanout)
    controller.bus.add_listener(app.state.teleop)
    app.state.motions = MotionRunner(controller)
    controller.bus.add_listener(app.state.motions)
    app.state.calibration = make_calibration(app, settings, controller, app.state.motions)
    stack.callback(app.state.calibration.abandon, "abandoned: the server is stopping")
    app.state.viser_url = None
    if settings.viser:
        await _start_viser(app, settings, controller, stack)
    await _start_recording(app, settings, controller, stack)
    await _start_foxglove(app, settings, controller, stack)
    app.state.ros2 = await _start_ros2(settings, controller, stack) if settings.ros2 else None
    keeper = OdometryKeeper(controller, stale_after=stale_after(settings.poll_hz))
    keeper.start()  # the host pose at 5 Hz while no status comes (Config, Emergency, silent)
    stack.push_async_callback(keeper.stop)
    app.state.odometry_keeper = keeper
    # Started last, so it stops first: zero the robot and close the port, then stop viser,
    # then the emulator.
    link.start()
    stack.callback(link.close)


async def _start_ros2(settings: Settings, controller: RobotController,
                      stack: contextlib.AsyncExitStack) -> Any:
    """The ROS 2 node `p3dx` in its own process, fed by the bus (`ros2/bridge.py`)."""
    from p3dx_web.ros2.bridge import Ros2Bridge  # the server side: imports nothing from ROS

    bridge = Ros2Bridge(controller, settings)
    await bridge.start()
    stack.push_async_callback(bridge.close)
    controller.bus.add_listener(bridge)
    return bridge


async def _start_replay(app: FastAPI, settings: Settings,
                        stack: contextlib.AsyncExitStack) -> None:
    """A recording instead of a robot: a link never started, the player as its observer's
    source, the same outputs (WS, scene) as live."""
    from p3dx_web.recording.replay import Player

    assert settings.replay is not None
    link = RobotLink(f"replay:{settings.replay.name}", BoardModel(), poll_hz=settings.poll_hz)
    controller = RobotController(settings, link, asyncio.get_running_loop(), replaying=True)
    app.state.controller = controller
    app.state.recording = None
    stack.callback(controller.bus.stop)
    app.state.odometry_fanout = OdometryFanout()
    app.state.teleop = TeleopHub(controller)
    controller.bus.add_listener(app.state.odometry_fanout)
    controller.bus.add_listener(app.state.teleop)
    app.state.viser_url = None
    if settings.viser:
        await _start_viser(app, settings, controller, stack)
    link.connected = controller.model.connected = True  # the mode comes from its exchanges
    player = await asyncio.to_thread(Player, settings.replay, controller,
                                     speed=settings.replay_speed, tracker=controller.model.tracker,
                                     on_state=controller.on_state)
    controller.on_state()
    app.state.replay = player
    player.begin()
    stack.callback(player.close)


async def _start_recording(app: FastAPI, settings: Settings, controller: RobotController,
                           stack: contextlib.AsyncExitStack) -> None:
    """Recording to MCAP (issue 16), when mcap is installed (a default dependency); it stops
    after the link, so the shutdown's zero is in the file."""
    app.state.recording = None
    try:
        from p3dx_web.recording.service import install
    except ImportError:
        if settings.record:
            raise RuntimeError("recording needs mcap and foxglove-sdk, which the install "
                               "brings: .venv/bin/pip install -e . (in the repository's "
                               "folder)") from None
        return
    app.state.recording = await install(app, settings, controller, stack)


async def _start_foxglove(app: FastAPI, settings: Settings, controller: RobotController,
                          stack: contextlib.AsyncExitStack) -> None:
    """Foxglove live on its own port, behind the access layer (needs foxglove-sdk)."""
    app.state.foxglove = None
    app.state.foxglove_url = None
    if not settings.foxglove:
        return
    if importlib.util.find_spec("foxglove") is None:
        log.warning("Foxglove live needs foxglove-sdk, which the install brings "
                    "(.venv/bin/pip install -e . in the repository's folder); not serving it")
        return
    from p3dx_web.core.addresses import PortInUse
    from p3dx_web.foxglove.endpoint import start_foxglove

    try:
        await start_foxglove(app, settings, controller, stack)
    except PortInUse as exc:  # taken since the CLI's check: one line, not a traceback
        app.state.startup_error = exc
        raise


def _quiet_viser(host: str, port: int) -> Any:
    """A ViserServer, with its start-up banner kept off stdout (we print one ready line)."""
    import viser

    with contextlib.redirect_stdout(io.StringIO()):
        return viser.ViserServer(host=host, port=port, verbose=False)


def _quiet_stop(server: Any) -> None:
    """Stop viser without its "Server stopped" line on stdout."""
    with contextlib.redirect_stdout(io.StringIO()):
        server.stop()


async def _start_viser(app: FastAPI, settings: Settings, controller: RobotController,
                       stack: contextlib.AsyncExitStack) -> None:
    """The 3D scene: a viser server on the API's host, a RobotScene following odometry."""
    server = await asyncio.to_thread(_quiet_viser, settings.host, settings.viser_port)
    if settings.viser_port not in (0, server.get_port()):
        # viser takes the next free port by itself; the operator asked for this one.
        _quiet_stop(server)
        app.state.startup_error = PortInUse(settings.host, settings.viser_port, "--viser-port")
        raise app.state.startup_error
    stack.callback(_quiet_stop, server)
    # A wildcard host stays in the URL: the page puts its own host name in its place, so a
    # LAN browser embeds the scene from the machine it reached, not from its own loopback.
    shown_host = "[::]" if settings.host == "::" else settings.host
    app.state.viser_url = f"http://{shown_host}:{server.get_port()}/"
    try:
        from p3dx_web.scene.viser_scene import RobotScene
    except ImportError:
        log.warning("p3dx_web.scene.viser_scene is not there: the 3D scene shows no robot")
        return
    scene: Any = RobotScene(server, show_truth=settings.demo)
    demo_board = app.state.demo
    listener = SceneListener(scene, demo_board.truth.odom if demo_board is not None else None)
    controller.bus.add_listener(listener)
    stack.callback(controller.bus.remove_listener, listener)  # before viser stops
