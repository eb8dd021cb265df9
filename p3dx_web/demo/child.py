"""`python -m p3dx_web.demo.child`: the demo's emulated board in a process of its own.

It serves the board on a raw pty at the real line rate, so the server's link opens it like a
real board, and speaks JSON lines with the server on stdin/stdout (the side channel):

- out: `{"ready": PTY, "config": {...}}` once; then `{"truth": [x, y, theta]}` every
  TRUTH_PERIOD; `{"id": N, "ok": true, "result": ...}` or `{"id": N, "error": TEXT}` per
  command;
- in: `{"id": N, "op": "power_cycle"}` or `{"id": N, "op": "board", "action": NAME,
  "uart_error": CODE, "volts": V}` (an `emulator.controls.BoardAction`: buttons, a UART
  error, the battery, a dump of the board's state).

Its pacing and control loop never wait for the server's interpreter lock. It exits when its
stdin closes (the server stopped or died); SIGINT is left to the server, which stops the link
(zero to the board) before it closes this process's stdin.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import os
import select
import signal
import sys
import time
from typing import Any

from emulator import Emulator, EmulatorConfig, controls
from emulator.transport import EmulatorHandle, serve_pty

TRUTH_PERIOD = 0.05
"""s: how often the true pose goes out (20 Hz: the scene draws it at 4 Hz)."""
NICE = -5
"""The child's priority where allowed: the board keeps time when the machine is busy."""
SWITCH_INTERVAL = 0.0005
"""s: the pacing thread gets the interpreter back quickly from this process's main thread."""


def _raise_priority() -> None:
    """Run before the host's other processes if the system allows it (else as it is)."""
    with contextlib.suppress(OSError):
        os.setpriority(os.PRIO_PROCESS, 0, NICE)


def _send(message: dict[str, Any]) -> None:
    sys.stdout.write(json.dumps(message, separators=(",", ":")) + "\n")
    sys.stdout.flush()


def board_action(fields: dict[str, Any]) -> controls.BoardAction:
    """The board action a command's fields name (ValueError for one no board takes)."""
    return controls.BoardAction(str(fields.get("action")), uart_error=fields.get("uart_error"),
                                volts=fields.get("volts"))


def handle_command(handle: EmulatorHandle, request: dict[str, Any]) -> dict[str, Any]:
    """Carry out one command from the server; its answer (an error never ends the process)."""
    ident = request.get("id")
    op = request.get("op")
    try:
        if op == "power_cycle":
            handle.power_cycle()
            result: Any = None
        elif op == "board":
            result = handle.control(board_action(request))
        else:
            raise ValueError(f"unknown op {op!r}")
    except (ValueError, RuntimeError) as exc:
        return {"id": ident, "error": str(exc)}
    return {"id": ident, "ok": True, "result": result}


def serve(handle: EmulatorHandle) -> int:
    """Truth out at a steady rate, commands in, until stdin closes."""
    stdin = sys.stdin.buffer
    pending = b""
    next_truth = time.monotonic()
    while True:
        now = time.monotonic()
        if now >= next_truth:
            with handle.lock:
                truth = handle.emulator.ground_truth
            _send({"truth": [truth.x, truth.y, truth.theta]})
            next_truth = max(next_truth + TRUTH_PERIOD, now)
        if handle.error is not None:
            print(f"p3dx-web demo board: transport failed: {handle.error}", file=sys.stderr)
            return 1
        readable, _, _ = select.select([stdin], [], [], max(0.0, next_truth - time.monotonic()))
        if not readable:
            continue
        chunk = os.read(stdin.fileno(), 65536)
        if not chunk:
            return 0
        pending += chunk
        *lines, pending = pending.split(b"\n")
        for line in lines:
            if line.strip():
                try:
                    request = json.loads(line)
                except json.JSONDecodeError:
                    _send({"id": None, "error": "not a JSON line"})
                    continue
                _send(handle_command(handle, request if isinstance(request, dict) else {}))


def main(argv: list[str] | None = None) -> int:
    """Start the board on a pty, say where, then serve the side channel."""
    parser = argparse.ArgumentParser(prog="python -m p3dx_web.demo.child")
    parser.add_argument("--config", default="{}", help="EmulatorConfig fields as JSON")
    parser.add_argument("--baud", type=int, default=115200)
    args = parser.parse_args(argv)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _raise_priority()
    sys.setswitchinterval(SWITCH_INTERVAL)
    try:
        config = EmulatorConfig.from_mapping(json.loads(args.config))
        handle = serve_pty(Emulator(config), baud=args.baud)
    except (OSError, ValueError, TypeError) as exc:
        print(f"p3dx-web demo board: {exc}", file=sys.stderr)
        return 2
    with handle:
        _send({"ready": handle.url, "config": dataclasses.asdict(config)})
        with contextlib.suppress(BrokenPipeError):
            return serve(handle)
    return 0


if __name__ == "__main__":
    sys.exit(main())
