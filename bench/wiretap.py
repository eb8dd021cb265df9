"""A `p3dx-web` process whose serial writes are stamped: `python -m bench.wiretap TAP [ARGS...]`.

Runs the real CLI (ARGS as for `p3dx-web`) with three thin wrappers set from outside, as
`bench/latency.py` does in-process: every write `FramedPort` hands its port (the link's write
stamps), every teleop text `TeleopHub.handle` gets, and every `RobotController.emergency`
call. Stamps are `time.time()`, the wall clock the page's `performance.timeOrigin +
performance.now()` also reads on the same machine. A writer thread appends them to TAP as
lines `tx STAMP HEX`, `ws STAMP TEXT` and `estop STAMP`; nothing but a list append happens on
the link thread. `WireTap` reads the file back.
"""

from __future__ import annotations

import contextlib
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from protocol import FRAME_SIZE, Message, ProtocolError, decode

FLUSH_PERIOD = 0.01
"""s between the writer thread's appends to the tap file."""


def install(path: Path) -> threading.Event:
    """Wrap the link's writes, teleop receipts and e-stop calls; return the writer's stop flag."""
    from p3dx_web.api import ws
    from p3dx_web.control import controller as robot
    from p3dx_web.link import wire

    records: list[str] = []
    stop = threading.Event()
    framed_init = wire.FramedPort.__init__

    def tapped_init(self: Any, port: Any, **kwargs: Any) -> None:
        framed_init(self, port, **kwargs)
        write = self.port.write

        def stamped_write(data: bytes) -> Any:
            records.append(f"tx {time.time():.6f} {bytes(data).hex()}")
            return write(data)

        self.port.write = stamped_write

    handle = ws.TeleopHub.handle

    def tapped_handle(self: Any, client: str, text: str) -> str | None:
        records.append(f"ws {time.time():.6f} {' '.join(text.split())}")
        result: str | None = handle(self, client, text)
        return result

    emergency = robot.RobotController.emergency

    async def tapped_emergency(self: Any, active: bool, source: str, **options: Any) -> Any:
        if active:
            records.append(f"estop {time.time():.6f}")
        return await emergency(self, active, source, **options)

    wire.FramedPort.__init__ = tapped_init  # type: ignore[method-assign]
    ws.TeleopHub.handle = tapped_handle  # type: ignore[method-assign]
    robot.RobotController.emergency = tapped_emergency  # type: ignore[method-assign]

    def writer() -> None:
        with path.open("a", buffering=1) as out:
            while True:
                stopping = stop.wait(FLUSH_PERIOD)
                count = len(records)
                if count:
                    out.write("\n".join(records[:count]) + "\n")
                    del records[:count]
                if stopping:
                    return

    threading.Thread(target=writer, name="bench-wiretap", daemon=True).start()
    return stop


@dataclass(frozen=True)
class Frame:
    """One frame the link wrote: when, and the message (None for a filler or garbage)."""

    stamp: float
    message: Message | None


class WireTap:
    """Reads a tap file as it grows: frames written, teleop texts and e-stops received."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.frames: list[Frame] = []
        self.teleop: list[tuple[float, str]] = []
        self.estops: list[float] = []
        self._offset = 0

    def poll(self) -> None:
        """Read whatever complete lines were appended since the last poll."""
        if not self.path.exists():
            return
        with self.path.open("rb") as tap:
            tap.seek(self._offset)
            chunk = tap.read()
        end = chunk.rfind(b"\n") + 1
        self._offset += end
        for line in chunk[:end].decode().splitlines():
            kind, stamp, *rest = line.split(" ", 2)
            when = float(stamp)
            if kind == "tx":
                data = bytes.fromhex(rest[0])
                message = None
                if len(data) == FRAME_SIZE:
                    with contextlib.suppress(ProtocolError):
                        message = decode(data)
                self.frames.append(Frame(when, message))
            elif kind == "ws":
                self.teleop.append((when, rest[0] if rest else ""))
            elif kind == "estop":
                self.estops.append(when)


def main(argv: list[str]) -> int:
    """Install the tap, then run the CLI with the remaining arguments."""
    from p3dx_web.cli import main as cli_main

    stop = install(Path(argv[0]))
    try:
        return cli_main(argv[1:])
    finally:
        stop.set()
        time.sleep(2 * FLUSH_PERIOD)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
