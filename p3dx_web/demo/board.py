"""The demo's board as the server sees it: a pty to open like a real one, truth, and commands.

`ChildBoard` (the default) runs `p3dx_web.demo.child` in a process of its own; `ThreadBoard`
runs the emulator on a thread of this process, for tests that reach into its internals.
Both offer the same surface: `url`, `truth` (a `DemoTruth`), `config`, `power_cycle()`,
`control(action)` and `close()`. A child that dies is an unplugged board: its pty closes, the
link goes down, and every command fails with `BoardGone` at once instead of waiting.
"""

from __future__ import annotations

import contextlib
import json
import logging
import select
import subprocess
import sys
import threading
import time
from typing import Any

from emulator import Emulator, EmulatorConfig, controls
from emulator.transport import EmulatorHandle, serve_pty
from p3dx_web.core.types import Pose
from p3dx_web.demo.truth import DemoTruth

log = logging.getLogger(__name__)
START_TIMEOUT = 30.0
"""s: the child's imports and pty, on a loaded machine."""
COMMAND_TIMEOUT = 3.0
"""s: a command the child has not answered by then fails (the server never hangs on it)."""
STOP_TIMEOUT = 3.0


class BoardGone(RuntimeError):
    """The demo board's process is not running (like an unplugged board)."""


class BoardRefused(ValueError):
    """The board refused the command (bad input, or not possible in its state)."""


class ChildBoard:
    """The emulator in a child process, its pty opened by the server's link."""

    def __init__(self, config: EmulatorConfig, *, baud: int = 115200) -> None:
        fields = dict(vars(config))
        self._process = subprocess.Popen(
            [sys.executable, "-m", "p3dx_web.demo.child", "--config", json.dumps(fields),
             "--baud", str(baud)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, close_fds=True)
        self._latest: Pose | None = None
        self._pending: dict[int, tuple[threading.Event, list[dict[str, Any]]]] = {}
        self._lock = threading.Lock()
        self._next_id = 0
        self._closing = False
        self.truth = DemoTruth(lambda: self._latest)
        try:
            ready = self._read_ready()
        except BaseException:
            self._stop_process()
            raise
        self.url: str = ready["ready"]
        self.config = EmulatorConfig.from_mapping(ready.get("config", {}))
        self._reader = threading.Thread(target=self._read, name="p3dx-demo-board", daemon=True)
        self._reader.start()

    @property
    def pid(self) -> int:
        """The child's process id."""
        return self._process.pid

    @property
    def alive(self) -> bool:
        """Whether the board's process runs."""
        return self._process.poll() is None

    def _read_ready(self) -> dict[str, Any]:
        """The child's first line, within START_TIMEOUT, or RuntimeError."""
        assert self._process.stdout is not None
        fd = self._process.stdout.fileno()
        deadline = time.monotonic() + START_TIMEOUT
        while True:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([fd], [], [], left)[0]:
                raise RuntimeError("the demo board did not start in time")
            line = self._process.stdout.readline()
            if not line:
                raise RuntimeError(f"the demo board did not start (exit {self._process.wait()})")
            message = json.loads(line)
            if "ready" in message:
                return dict(message)

    def _read(self) -> None:
        """Truth samples and answers, until the child's stdout ends."""
        assert self._process.stdout is not None
        for line in self._process.stdout:
            try:
                message = json.loads(line)
            except json.JSONDecodeError:
                continue
            truth = message.get("truth")
            if truth is not None:
                self._latest = Pose(float(truth[0]), float(truth[1]), float(truth[2]))
                continue
            with self._lock:
                waiter = self._pending.pop(message.get("id"), None)
            if waiter is not None:
                waiter[1].append(message)
                waiter[0].set()
        code = self._process.wait()
        if not self._closing:
            log.error("the demo board's process exited (code %s): the link sees it unplugged",
                      code)
        with self._lock:
            waiters, self._pending = list(self._pending.values()), {}
        for event, _ in waiters:
            event.set()

    def request(self, op: str, **fields: Any) -> Any:
        """Send one command, wait for its answer; BoardGone or BoardRefused if not done."""
        if not self.alive or self._closing:
            raise BoardGone("the demo board's process is not running")
        event, box = threading.Event(), list[dict[str, Any]]()
        with self._lock:
            self._next_id += 1
            ident = self._next_id
            self._pending[ident] = (event, box)
        line = json.dumps({"id": ident, "op": op, **fields}) + "\n"
        try:
            assert self._process.stdin is not None
            self._process.stdin.write(line.encode())
            self._process.stdin.flush()
        except (OSError, ValueError):
            with self._lock:
                self._pending.pop(ident, None)
            raise BoardGone("the demo board's process is not running") from None
        if not event.wait(COMMAND_TIMEOUT) or not box:
            with self._lock:
                self._pending.pop(ident, None)
            raise BoardGone("the demo board's process did not answer")
        answer = box[0]
        if "error" in answer:
            raise BoardRefused(answer["error"])
        return answer.get("result")

    def power_cycle(self) -> None:
        """The board's reset button: firmware at power-up, the robot where it is."""
        self.request("power_cycle")

    def control(self, action: controls.BoardAction) -> Any:
        """A board input (button edge, UART error, battery) or a dump; the dump's state."""
        return self.request("board", action=action.name, uart_error=action.uart_error,
                            volts=action.volts)

    def kill(self) -> None:
        """End the child at once (a crash, for tests): the link then sees an unplugged board."""
        self._process.kill()

    def close(self) -> None:
        """Close its stdin (it exits), then wait; kill it if it does not go; idempotent."""
        self._closing = True
        self._stop_process()

    def _stop_process(self) -> None:
        process = self._process
        if process.stdin is not None:
            with contextlib.suppress(OSError):
                process.stdin.close()
        try:
            process.wait(timeout=STOP_TIMEOUT)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(timeout=STOP_TIMEOUT)
        reader = getattr(self, "_reader", None)
        if reader is not None and reader is not threading.current_thread():
            reader.join(timeout=STOP_TIMEOUT)  # it ends at the child's end of output
        if process.stdout is not None and (reader is None or not reader.is_alive()):
            process.stdout.close()


class ThreadBoard:
    """The emulator on a thread of this process (`handle` is the `EmulatorHandle`, for tests
    that poke the firmware directly); it shares the server's interpreter lock."""

    def __init__(self, config: EmulatorConfig, *, baud: int = 115200) -> None:
        self.config = config
        self.handle: EmulatorHandle = serve_pty(Emulator(config), baud=baud)
        self.url = self.handle.url
        self.truth = DemoTruth(self._sample)
        self.alive = True

    def _sample(self) -> Pose:
        with self.handle.lock:
            world = self.handle.emulator.ground_truth
        return Pose(world.x, world.y, world.theta)

    def power_cycle(self) -> None:
        """The board's reset button."""
        self.handle.power_cycle()

    def control(self, action: controls.BoardAction) -> Any:
        """A board input or a dump, on the emulator's thread."""
        try:
            return self.handle.control(action)
        except ValueError as exc:
            raise BoardRefused(str(exc)) from None

    def close(self) -> None:
        """Stop the emulator's thread and close the pty."""
        self.alive = False
        self.handle.close()


DemoBoard = ChildBoard | ThreadBoard


def start_board(config: EmulatorConfig, *, in_process: bool = False) -> DemoBoard:
    """The demo's board: in a child process unless in_process."""
    return ThreadBoard(config) if in_process else ChildBoard(config)



