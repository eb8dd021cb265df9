"""`p3dx-web`: start the server (flags map onto `Settings`; `P3DX_*` env vars fill the rest)."""

from __future__ import annotations

import os
import signal
import sys
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # every other import happens inside main(), where Ctrl-C is one line
    import argparse

    import uvicorn

    from p3dx_web.core.settings import Settings

STOPPED = "p3dx-web: stopped (Ctrl-C)"


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface; every flag left out keeps the env/default value."""
    import argparse

    parser = argparse.ArgumentParser(
        prog="p3dx-web", argument_default=argparse.SUPPRESS,
        description="The Pioneer-3DX web dashboard and teleoperation server: drive the robot\n"
                    "from a browser, read its odometry over HTTP and WebSocket, watch it in 3D.",
        epilog="examples:\n"
               "  p3dx-web --demo                     try it with the built-in emulated robot\n"
               "  p3dx-web                            the real robot, found on USB by its id\n"
               "  p3dx-web --list-ports               the serial ports this machine has\n"
               "  p3dx-web udev-rule [--install]      the udev rule: /dev/p3dx, no "
               "ModemManager\n"
               "  p3dx-web --host 0.0.0.0             reachable from other machines (a token is "
               "generated)\n\n"
               "Every flag can also be set as an environment variable P3DX_<FLAG> "
               "(e.g. P3DX_TOKEN, P3DX_PORT).\nOpen the URL it prints; the API docs are at "
               "/docs on the same address.",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--serial", metavar="DEVICE",
                        help="the robot's serial port, a pyserial URL such as "
                             "socket://HOST:PORT, or auto (the default): the one board found "
                             "by its USB id (ST-LINK 0483:374B and newer)")
    source.add_argument("--list-ports", action="store_true",
                        help="print the serial ports this machine has, the board's marked, "
                             "and exit")
    source.add_argument("--demo", action="store_true",
                        help="drive a built-in emulated robot instead (no hardware needed)")
    source.add_argument("--replay", metavar="FILE",
                        help="serve a recording (MCAP) read-only instead of a robot")
    parser.add_argument("--wait", action="store_true",
                        help="with --serial auto: wait for the board to be plugged in and "
                             "powered instead of stopping")
    parser.add_argument("--speed", type=float, dest="replay_speed", metavar="X",
                        help="with --replay: replay speed factor (default 1)")
    parser.add_argument("--host", metavar="ADDRESS",
                        help="address to listen on (default 127.0.0.1, this machine only; "
                             "0.0.0.0 for every network, which needs a token)")
    parser.add_argument("--port", type=int, help="dashboard and API port (default 8000)")
    parser.add_argument("--viser-port", type=int, metavar="PORT",
                        help="3D scene port (default 8080)")
    parser.add_argument("--no-viser", dest="viser", action="store_false",
                        help="no 3D scene")
    parser.add_argument("--poll-hz", type=float, metavar="HZ",
                        help="how often the robot is asked for its status (default 50)")
    parser.add_argument("--crc", choices=["on", "off"],
                        help="checksums on the serial line (default on)")
    parser.add_argument("--firmware", choices=["stock", "fixed"],
                        help="stock (default): the board cannot leave Run without a reset, so "
                             "the server refuses Run → Config; fixed: a patched board")
    parser.add_argument("--profile", metavar="FILE",
                        help="TOML file of robot/PID/LED settings sent to the robot whenever it "
                             "is next seen in Config mode (link up, power cycle, leaving "
                             "Emergency)")
    parser.add_argument("--control-hz", type=float, metavar="HZ",
                        help="the robot board's control-loop rate, for its odometry "
                             "(default 96 MHz / 65536 = 1464.8)")
    parser.add_argument("--demo-profile", metavar="FILE",
                        help="with --demo: TOML whose [emulator] table is the emulated robot's "
                             "physics (e.g. a true baseline other than the one it is told)")
    parser.add_argument("--command-timeout", type=float, metavar="S",
                        help="seconds a velocity command lasts unless renewed (default 0.5)")
    parser.add_argument("--max-linear", type=float, metavar="M/S",
                        help="top speed allowed (default 0.75, at most 1.2)")
    parser.add_argument("--max-angular", type=float, metavar="RAD/S",
                        help="top turn rate allowed (default 2.0, at most 5.2)")
    parser.add_argument("--max-linear-accel", type=float, metavar="M/S²",
                        help="speed-up limit (default 1.0)")
    parser.add_argument("--max-angular-accel", type=float, metavar="RAD/S²",
                        help="turn speed-up limit (default 3.0)")
    parser.add_argument("--log-level", choices=["debug", "info", "warning", "error"],
                        help="what the terminal log shows (default info)")
    parser.add_argument("--token", help="secret needed to drive or change anything")
    parser.add_argument("--private", action="store_true",
                        help="reading the state needs the token too")
    parser.add_argument("--allow-origin", action="append", metavar="URL",
                        help="another web page allowed to use the API (repeatable)")
    parser.add_argument("--foxglove-port", type=int, metavar="PORT",
                        help="Foxglove live WebSocket port (default 8765)")
    parser.add_argument("--no-foxglove", dest="foxglove", action="store_false",
                        help="no Foxglove live endpoint")
    parser.add_argument("--foxglove-control", action="store_true",
                        help="let Foxglove's Teleop panel drive and its services change the "
                             "mode (same origin and token rules as the API)")
    parser.add_argument("--record", metavar="DIR", dest="record_dir",
                        help="record every frame to MCAP files in DIR from start-up")
    parser.add_argument("--ros2", action="store_true",
                        help="also run the ROS 2 node p3dx (needs the ros2 extra)")
    parser.add_argument("--ros2-domain-id", type=int, metavar="ID",
                        help="ROS_DOMAIN_ID for the node (default: the environment's)")
    parser.add_argument("--ros2-command-timeout", type=float, metavar="S",
                        help="seconds a ROS 2 Twist lasts unless renewed (default 0.5)")
    parser.add_argument("--ros2-args", metavar="ARGS",
                        help='ROS 2 node arguments, e.g. "-r __ns:=/robot1"')
    return parser


class UsageError(ValueError):
    """A flag given where it cannot work (one line: which, and what it needs)."""


def settings_from_args(argv: list[str] | None) -> Settings:
    """Settings from flags over env; ValidationError or UsageError (one line) if bad."""
    from p3dx_web.core.access import generate_token, is_loopback_host
    from p3dx_web.core.settings import Settings

    values: dict[str, Any] = vars(build_parser().parse_args(argv))
    values.pop("list_ports", None)
    if "replay_speed" in values and "replay" not in values:
        raise UsageError(f"--speed {values['replay_speed']:g} is the replay speed: it needs "
                         "--replay FILE (the robot's own speed limit is --max-linear)")
    if values.get("wait") and values.get("serial", "auto") != "auto":
        raise UsageError("--wait waits for the board to appear: it goes with --serial auto "
                         "(the default), not with a named port")
    if "crc" in values:
        values["crc"] = values["crc"] == "on"
    if "record_dir" in values:
        values["record"] = True
    settings = Settings(**values)
    if settings.token is None and not is_loopback_host(settings.host):
        settings = settings.model_copy(update={"token": generate_token()})
    return settings


def dashboard_urls(settings: Settings, port: int, hosts: list[str] | None = None) -> list[str]:
    """The dashboard's URLs with the token, other machines' addresses first, loopback last."""
    from p3dx_web.core.addresses import reachable_hosts

    query = f"?token={settings.token}" if settings.token else ""
    if hosts is None:
        hosts = reachable_hosts(settings.host)
    return [f"http://{host}:{port}/{query}" for host in hosts]


def ready_line(settings: Settings, port: int, hosts: list[str] | None = None,
               foxglove: str | None = None, recording: str | None = None) -> str:
    """The one line printed once the server accepts connections.

    On a wildcard host it names the addresses other machines can use (`hosts`, found from
    this machine's interfaces when not given), loopback last; then Foxglove live's URL and
    the recording file when there are."""
    urls = dashboard_urls(settings, port, hosts)
    also = f" (also {', '.join(urls[1:])})" if len(urls) > 1 else ""
    line = f"p3dx-web: dashboard at {urls[0]}{also}"
    if foxglove:
        line += f"; Foxglove at {foxglove}"
    if recording:
        line += f"; recording to {recording}"
    return line


def _started_extras(app: Any) -> dict[str, str | None]:
    """Foxglove live's URL and the file being recorded, from a started app."""
    state = app.state
    service = getattr(state, "recording", None)
    recorder = getattr(service, "recorder", None)
    path = getattr(getattr(recorder, "writer", None), "path", None)
    if service is not None and recorder is not None and path is None:  # not opened yet
        path = f"{service.directory}{os.sep}"
    return {"foxglove": getattr(state, "foxglove_url", None),
            "recording": str(path) if path is not None else None}


def _show_qr(settings: Settings, url: str) -> None:
    """The dashboard URL as a QR code when a phone may open it: on stdout, under the ready
    line (as a service, stdout is the journal: `journalctl -u p3dx-web` shows it too)."""
    from p3dx_web.core.access import is_loopback_host
    from p3dx_web.startup.qr import qr_text

    if is_loopback_host(settings.host) or "://127." in url or "://[::1]" in url:
        return
    print(f"p3dx-web: for a phone on this network, scan:\n{qr_text(url)}", flush=True)


async def serve(settings: Settings) -> bool:
    """Run uvicorn until Ctrl-C/SIGTERM (the lifespan then zeroes the robot and stops all).

    Return False if it never started (lifespan failed); PortInUse for a busy viser port."""
    import asyncio
    import logging

    import uvicorn

    from p3dx_web.app import create_app
    from p3dx_web.serving import bound_port, uvicorn_config

    app = create_app(settings)
    server = uvicorn.Server(uvicorn_config(app, settings))
    # A start-up error we explain in one line (a busy viser port) is not also a traceback.
    quiet = logging.getLogger("uvicorn.error")
    quiet.addFilter(lambda _record: app.state.startup_error is None)
    task = asyncio.create_task(_serve_until_exit(server))
    while not server.started and not task.done():
        await asyncio.sleep(0.02)
    port = _serving_port(server, bound_port)
    if port is not None:  # None: Ctrl-C came while it started (it is stopping)
        from p3dx_web.core.addresses import reachable_hosts

        hosts = reachable_hosts(settings.host)
        print(ready_line(settings, port, hosts, **_started_extras(app)), flush=True)
        _show_qr(settings, dashboard_urls(settings, port, hosts)[0])
    await task
    if app.state.startup_error is not None:
        raise app.state.startup_error
    return bool(server.started)


def _serving_port(server: uvicorn.Server, bound_port: Any) -> int | None:
    """The port a started server listens on, or None once it is stopping (its sockets may
    be closed already: a Ctrl-C during start-up)."""
    if not server.started or server.should_exit:
        return None
    try:
        port: int = bound_port(server)
    except IndexError:
        return None
    return port


async def _serve_until_exit(server: uvicorn.Server) -> None:
    """server.serve(), with uvicorn's SystemExit on a failed start turned into a return."""
    import contextlib

    with contextlib.suppress(SystemExit):
        await server.serve()


def _exit_cleanly(signum: int, frame: object) -> None:
    """SIGTERM outside uvicorn's own handling (it re-raises the signal after shutdown)."""
    raise SystemExit(0)


def _recording_problem(settings: Settings) -> str | None:
    """Why --replay cannot work (an unreadable file), else None."""
    if settings.replay is None:
        return None
    from p3dx_web.recording.replay import ReplayError, check

    try:
        check(settings.replay)
    except ReplayError as exc:
        return f"cannot replay {settings.replay}: {exc}"
    return None


def main(argv: list[str] | None = None) -> int:
    """Entry point: exit 2 on bad settings, profile, port or board, 1 if the server could not
    start otherwise; Ctrl-C at any moment is one line and exit 0."""
    args = sys.argv[1:] if argv is None else list(argv)
    try:
        _import_deferring_ctrl_c()
        if args[:1] == ["udev-rule"]:
            from p3dx_web.startup.commands import udev_rule
            return udev_rule(args[1:])
        if "--list-ports" in args:
            from p3dx_web.startup.commands import list_ports
            build_parser().parse_args(args)  # --help, unknown flags: as everywhere
            return list_ports()
        return _main(args)
    except KeyboardInterrupt:
        print(STOPPED, file=sys.stderr, flush=True)
        return 0


HEAVY_MODULES = ("pydantic", "pydantic_settings", "uvicorn", "serial", "segno",
                 "p3dx_web.app", "p3dx_web.serving", "p3dx_web.control.profile",
                 "p3dx_web.startup.commands", "p3dx_web.startup.messages")
"""Imported before anything else, with Ctrl-C held back: an interrupt inside an extension's
initialisation (pydantic-core's) aborts the interpreter instead of raising."""


def _import_deferring_ctrl_c() -> None:
    """Import HEAVY_MODULES with SIGINT held until they are in; then KeyboardInterrupt if one
    came meanwhile."""
    import importlib
    import threading

    if threading.current_thread() is not threading.main_thread():
        return
    came: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: came.append(signum))
    try:
        for name in HEAVY_MODULES:
            importlib.import_module(name)
    finally:
        signal.signal(signal.SIGINT, previous)
    if came:
        raise KeyboardInterrupt


def _main(args: list[str]) -> int:
    import asyncio

    from pydantic import ValidationError

    from p3dx_web.control.profile import (
        ProfileError,
        check_demo_profile,
        load_error_model,
        load_requests,
    )
    from p3dx_web.core.addresses import PortInUse, check_port_free
    from p3dx_web.core.logs import configure_logging
    from p3dx_web.core.settings import Settings
    from p3dx_web.link.ports import PortProblem
    from p3dx_web.ros2.environment import INSTALL_HINT as ROS2_HINT
    from p3dx_web.ros2.environment import available as ros2_available
    from p3dx_web.startup.commands import resolve_serial
    from p3dx_web.startup.messages import settings_error

    given = {name for name in vars(build_parser().parse_args(args))}
    try:
        settings = settings_from_args(args)
    except ValidationError as exc:
        print(f"p3dx-web: {settings_error(exc, Settings, given)}", file=sys.stderr)
        return 2
    except UsageError as exc:
        print(f"p3dx-web: {exc}", file=sys.stderr)
        return 2
    configure_logging(settings.log_level.upper())
    problem = _recording_problem(settings)
    if problem is not None:
        print(f"p3dx-web: {problem}", file=sys.stderr)
        return 2
    signal.signal(signal.SIGTERM, _exit_cleanly)
    try:
        if settings.profile is not None:
            load_requests(settings.profile)  # a bad profile stops us here, clearly
            load_error_model(settings.profile)
        if settings.demo_profile is not None:
            check_demo_profile(settings.demo_profile)
        if settings.ros2 and not ros2_available():
            print(f"p3dx-web: {ROS2_HINT}", file=sys.stderr)
            return 2
        check_port_free(settings.host, settings.port, "--port")
        if settings.viser:
            check_port_free(settings.host, settings.viser_port, "--viser-port")
        if settings.foxglove:
            check_port_free(settings.host, settings.foxglove_port,
                            "--foxglove-port (or --no-foxglove)")
        if not settings.demo and settings.replay is None:
            settings = settings.model_copy(update={"serial": resolve_serial(settings)})
        started = asyncio.run(serve(settings))
    except (ProfileError, PortInUse, PortProblem) as exc:
        print(f"p3dx-web: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(STOPPED, file=sys.stderr, flush=True)
        return 0
    return 0 if started else 1
