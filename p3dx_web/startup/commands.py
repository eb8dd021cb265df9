"""What the CLI does before serving: the board's port (auto, --wait, exclusive), --list-ports,
and `p3dx-web udev-rule [--install]`."""

from __future__ import annotations

import argparse
import logging
import os
import sys
import time
from pathlib import Path

from p3dx_web.core.settings import Settings
from p3dx_web.link import ports
from p3dx_web.startup import udev

log = logging.getLogger("p3dx_web.startup")
WAIT_POLL = 0.5
"""s between two looks for the board with --wait."""
STABLE_NAME = Path("/dev") / udev.DEVICE_NAME


def resolve_serial(settings: Settings, comports: ports.Comports | None = None) -> str:
    """The port to open: the one board by USB id for "auto" (waiting with --wait), checked
    free; PortProblem (one line) when there is none, several, or it is taken or denied."""
    url = settings.serial
    if url == ports.AUTO:
        url = _find_board(settings.wait, comports or ports.list_ports.comports)
    if "://" not in url:
        ports.check_free(url)
        others = ports.holders(url)  # programs that do not lock it (a terminal, a prober)
        if others:
            log.warning("%s is also open in %s: what it reads, the server does not get",
                        url, ", ".join(others))
    return url


def _find_board(wait: bool, comports: ports.Comports) -> str:
    said = False
    while True:
        try:
            device = ports.pick_board(comports)
        except ports.NoBoard:
            if not wait or ports.find_boards(comports):
                raise  # none without --wait, or several: the operator must say which
            if not said:
                log.info("waiting for the robot board (%s): plug it in and power it; Ctrl-C "
                         "stops", ports.LOOKED_FOR)
                said = True
            time.sleep(WAIT_POLL)
            continue
        chosen = _stable_name(device)
        board = next(p for p in ports.find_boards(comports) if p.device == device)
        log.info("the robot board is %s (%s)", chosen, ports.describe(board))
        return chosen


def _stable_name(device: str) -> str:
    """/dev/p3dx when the udev rule made it for this device (it survives a new ACM number)."""
    try:
        if os.path.realpath(STABLE_NAME) == os.path.realpath(device):
            return str(STABLE_NAME)
    except OSError:
        pass
    return device


def list_ports(comports: ports.Comports | None = None) -> int:
    """`p3dx-web --list-ports`: every serial port, the board's marked; exit 0."""
    for line in ports.list_lines(comports or ports.list_ports.comports):
        print(line)
    return 0


def udev_rule(args: list[str]) -> int:
    """`p3dx-web udev-rule [--install [--to FILE]]`: print the rule, or install it."""
    parser = argparse.ArgumentParser(
        prog="p3dx-web udev-rule",
        description="The udev rule for the robot's board: /dev/p3dx, group dialout, mode 0660, "
                    "and ModemManager does not probe it. Without --install it is printed.")
    parser.add_argument("--install", action="store_true",
                        help=f"write it to {udev.RULES_PATH} and reload udev (needs root)")
    parser.add_argument("--to", type=Path, metavar="FILE",
                        help="with --install: write it here instead (no reload)")
    options = parser.parse_args(args)
    if options.to is not None and not options.install:
        print("p3dx-web: --to goes with --install", file=sys.stderr)
        return 2
    if not options.install:
        sys.stdout.write(udev.rule_text())
        return 0
    try:
        done = udev.install(options.to or udev.RULES_PATH)
    except udev.InstallError as exc:
        print(f"p3dx-web: {exc}", file=sys.stderr)
        return 2
    for line in done:
        print(f"p3dx-web: {line}")
    return 0
