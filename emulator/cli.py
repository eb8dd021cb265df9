"""`p3dx-emulator`: run the emulated Pioneer-3DX board behind a pty or a TCP port.

By default it is the real board: 115200 baud on both directions, answers sent blocking (a
byte sent while it answers is held, a second one overruns), the control loop and the HAL
clock stalled while it answers. `--baud 0` gives an unpaced line for fast tests.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
import tomllib
from typing import Any, TextIO

from . import controls
from .board import Emulator
from .config import EmulatorConfig
from .transport import EmulatorHandle, serve_pty, serve_tcp

REAL_BAUD = 115200


def _host_port(text: str) -> tuple[str, int]:
    """HOST:PORT for --tcp."""
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT, got {text!r}")
    return host, int(port)


def _rate(text: str) -> float:
    """A probability for --drop-rate / --corrupt-rate."""
    value = float(text)
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"a rate is in [0, 1], got {text}")
    return value


def _baud(text: str) -> int:
    """--baud: a positive rate, or 0 for the unpaced line."""
    if not text.isdigit():
        raise argparse.ArgumentTypeError(f"a baud rate is a whole number >= 0, got {text!r}")
    return int(text)


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface."""
    parser = argparse.ArgumentParser(
        prog="p3dx-emulator", description=__doc__, epilog=controls.HELP,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    where = parser.add_mutually_exclusive_group(required=True)
    where.add_argument("--pty", action="store_true", help="serve on a new pseudo-terminal")
    where.add_argument("--tcp", type=_host_port, metavar="HOST:PORT", help="listen on TCP")
    parser.add_argument("--link", metavar="PATH", help="with --pty: make PATH a symlink to it")
    parser.add_argument("--baud", type=_baud, default=REAL_BAUD,
                        help="pace each direction to this rate, and the board's blocking "
                             "answers with it (default 115200, the real board: a byte sent "
                             "while it answers is held or overruns, and the control loop "
                             "stalls meanwhile); 0: an unpaced line, answers take no time")
    parser.add_argument("--control", action="store_true",
                        help="read board controls on stdin, one command a line (below)")
    parser.add_argument("--drop-rate", type=_rate, default=0.0, help="per-byte drop probability")
    parser.add_argument("--corrupt-rate", type=_rate, default=0.0, help="per-byte bit-flip rate")
    parser.add_argument("--seed", type=int, help="seed for faults and wheel slip")
    parser.add_argument("--profile", metavar="TOML",
                        help="the physical robot: an [emulator] table of EmulatorConfig fields, "
                             "or a [robot] table (firmware field names) taken as the true geometry")
    parser.add_argument("--true-baseline", type=float, metavar="M")
    parser.add_argument("--true-wheel-circumference-left", type=float, metavar="M")
    parser.add_argument("--true-wheel-circumference-right", type=float, metavar="M")
    parser.add_argument("--control-hz", type=float,
                        help="control-loop rate (default: the board's 96 MHz / 65536 = 1464.84)")
    parser.add_argument("--firmware", choices=("stock", "fixed"), default="stock",
                        help="stock: upstream 1d7d1ae as it runs, bugs included (default); "
                             "fixed: the bugs in firmware.md's 'What the code really does' fixed")
    parser.add_argument("--slip-noise", type=float)
    return parser


def _profile_values(path: str) -> dict[str, Any]:
    """EmulatorConfig fields from a profile file."""
    with open(path, "rb") as handle:
        data = tomllib.load(handle)
    if isinstance(data.get("emulator"), dict):
        return dict(data["emulator"])
    robot = data.get("robot")
    if not isinstance(robot, dict):
        raise ValueError(f"{path}: neither an [emulator] nor a [robot] table")
    mapping = {
        "baseline": "true_baseline",
        "wheel_circumference_left": "true_wheel_circumference_left",
        "wheel_circumference_right": "true_wheel_circumference_right",
    }
    values = {mapping[key]: value for key, value in robot.items() if key in mapping}
    if isinstance(robot.get("ticks_per_revolution_right"), int):
        # the right encoder counts ×4 on either firmware: four edges per line
        values["encoder_lines_per_revolution"] = round(robot["ticks_per_revolution_right"] / 4)
    return values


def config_from_args(args: argparse.Namespace) -> EmulatorConfig:
    """The EmulatorConfig the flags describe (flags override the profile)."""
    values: dict[str, Any] = _profile_values(args.profile) if args.profile else {}
    values["firmware"] = args.firmware
    for name in ("true_baseline", "true_wheel_circumference_left",
                 "true_wheel_circumference_right", "control_hz", "slip_noise", "seed"):
        if getattr(args, name) is not None:
            values[name] = getattr(args, name)
    return EmulatorConfig.from_mapping(values)


def read_controls(handle: EmulatorHandle, lines: TextIO, log: TextIO) -> None:
    """Apply each command line to the board until EOF; acknowledgements, errors and dumps
    go to log (one line each)."""
    for line in lines:
        if not line.strip():
            continue
        try:
            action = controls.parse(line)
            state = handle.control(action)
        except (ValueError, RuntimeError) as exc:
            print(f"p3dx-emulator: control: {exc}", file=log, flush=True)
            continue
        if state is not None:
            print(f"p3dx-emulator: state {json.dumps(state)}", file=log, flush=True)
        else:
            print(f"p3dx-emulator: control: ok {line.strip()}", file=log, flush=True)


def main(argv: list[str] | None = None) -> int:
    """Serve until SIGINT or SIGTERM."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        emulator = Emulator(config_from_args(args))
        faults = {"baud": args.baud or None, "drop_rate": args.drop_rate,
                  "corrupt_rate": args.corrupt_rate, "seed": args.seed}
        handle: EmulatorHandle
        if args.pty:
            handle = serve_pty(emulator, link=args.link, **faults)
            ready = f"p3dx-emulator: serial port {handle.url}"
        else:
            if args.link:
                parser.error("--link goes with --pty")
            host, port = args.tcp
            handle = serve_tcp(host, port, emulator, **faults)
            ready = f"p3dx-emulator: listening on {handle.url}"
    except (OSError, ValueError) as exc:
        print(f"p3dx-emulator: {exc}", file=sys.stderr)
        return 2
    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    with handle:
        print(ready, flush=True)
        if args.control:
            threading.Thread(target=read_controls, args=(handle, sys.stdin, sys.stderr),
                             name="p3dx-emulator-controls", daemon=True).start()
        while not stop.wait(0.5):
            if handle.error is not None:
                print(f"p3dx-emulator: transport failed: {handle.error}", file=sys.stderr)
                return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
