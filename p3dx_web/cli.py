"""`p3dx-web`: start the server (flags map onto `Settings`; `P3DX_*` env vars fill the rest)."""

from __future__ import annotations

import argparse
import asyncio
import signal
import sys
from typing import Any

import uvicorn
from pydantic import ValidationError

from .access import generate_token, is_loopback_host
from .app import create_app
from .profile import ProfileError, load_requests
from .ros2.environment import INSTALL_HINT as ROS2_HINT
from .ros2.environment import available as ros2_available
from .serving import bound_port, uvicorn_config
from .settings import Settings


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface; every flag left out keeps the env/default value."""
    parser = argparse.ArgumentParser(prog="p3dx-web", description=__doc__,
                                     argument_default=argparse.SUPPRESS)
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--serial", help="device path or pyserial URL (default /dev/ttyACM0)")
    source.add_argument("--demo", action="store_true", help="drive the built-in emulator")
    parser.add_argument("--host", help="bind address for API and viser (default 127.0.0.1)")
    parser.add_argument("--port", type=int, help="HTTP port (default 8000; 0 picks a free one)")
    parser.add_argument("--viser-port", type=int, help="viser port (default 8080)")
    parser.add_argument("--no-viser", dest="viser", action="store_false",
                        help="do not start the 3D scene")
    parser.add_argument("--poll-hz", type=float, help="status poll rate (default 50)")
    parser.add_argument("--crc", choices=["on", "off"], help="send real CRCs (default on)")
    parser.add_argument("--profile", help="TOML profile pushed when the link comes up in Config")
    parser.add_argument("--command-timeout", type=float, help="s a command holds (default 0.5)")
    parser.add_argument("--max-linear", type=float, help="m/s (default 0.75, at most 1.2)")
    parser.add_argument("--max-angular", type=float, help="rad/s (default 2.0, at most 5.2)")
    parser.add_argument("--max-linear-accel", type=float, help="m/s² (default 1.0)")
    parser.add_argument("--max-angular-accel", type=float, help="rad/s² (default 3.0)")
    parser.add_argument("--token", help="required on changing requests (P3DX_TOKEN)")
    parser.add_argument("--private", action="store_true", help="reads need the token too")
    parser.add_argument("--allow-origin", action="append", help="another trusted page origin")
    parser.add_argument("--ros2", action="store_true",
                        help="run the ROS 2 node `p3dx` beside the server (the ros2 extra)")
    parser.add_argument("--ros2-domain-id", type=int, help="ROS_DOMAIN_ID for the node")
    parser.add_argument("--ros2-command-timeout", type=float,
                        help="s a ROS 2 Twist holds (default 0.5)")
    parser.add_argument("--ros2-args", help='node arguments, e.g. "-r __ns:=/robot1"')
    return parser


def settings_from_args(argv: list[str] | None) -> Settings:
    """Settings from flags over env; ValidationError with a clear message if out of range."""
    values: dict[str, Any] = vars(build_parser().parse_args(argv))
    if "crc" in values:
        values["crc"] = values["crc"] == "on"
    settings = Settings(**values)
    if settings.token is None and not is_loopback_host(settings.host):
        settings = settings.model_copy(update={"token": generate_token()})
    return settings


def ready_line(settings: Settings, port: int) -> str:
    """The one line printed once the server accepts connections."""
    host = "127.0.0.1" if settings.host in ("0.0.0.0", "::") else settings.host
    query = f"?token={settings.token}" if settings.token else ""
    return f"p3dx-web: dashboard at http://{host}:{port}/{query}"


async def serve(settings: Settings) -> bool:
    """Run uvicorn until Ctrl-C/SIGTERM (the lifespan then zeroes the robot and stops all).

    Return False if it never started (port taken, lifespan failed)."""
    server = uvicorn.Server(uvicorn_config(create_app(settings), settings))
    task = asyncio.create_task(server.serve())
    while not server.started and not task.done():
        await asyncio.sleep(0.02)
    if server.started:
        print(ready_line(settings, bound_port(server)), flush=True)
    await task
    return bool(server.started)


def _exit_cleanly(signum: int, frame: object) -> None:
    """SIGTERM outside uvicorn's own handling (it re-raises the signal after shutdown)."""
    raise SystemExit(0)


def main(argv: list[str] | None = None) -> int:
    """Entry point: exit 2 on bad settings or profile, 1 if the server could not start."""
    try:
        settings = settings_from_args(argv)
    except ValidationError as exc:
        messages = "; ".join(f"{'.'.join(map(str, e['loc'])) or 'settings'}: {e['msg']}"
                             for e in exc.errors())
        print(f"p3dx-web: bad settings: {messages}", file=sys.stderr)
        return 2
    signal.signal(signal.SIGTERM, _exit_cleanly)
    try:
        if settings.profile is not None:
            load_requests(settings.profile)  # a bad profile stops us here, clearly
        if settings.ros2 and not ros2_available():
            print(f"p3dx-web: {ROS2_HINT}", file=sys.stderr)
            return 2
        started = asyncio.run(serve(settings))
    except ProfileError as exc:
        print(f"p3dx-web: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 0
    return 0 if started else 1
