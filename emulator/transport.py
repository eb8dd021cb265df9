"""Run an `Emulator` in real time behind a pty or TCP port, with line pacing and byte faults."""

from __future__ import annotations

import collections
import contextlib
import math
import os
import queue
import random
import select
import threading
import time
from collections.abc import Callable
from types import TracebackType
from typing import Any

from protocol import FRAME_SIZE

from . import controls
from .board import Emulator
from .endpoints import Endpoint, PtyEndpoint, TcpEndpoint

IDLE_WAKE_S = 0.005
"""How often the thread advances the model when no byte is due (virtual time stays drift-free)."""


def _check_rate(name: str, value: float) -> float:
    """A probability in [0, 1], or ValueError."""
    if not (isinstance(value, int | float) and math.isfinite(value) and 0.0 <= value <= 1.0):
        raise ValueError(f"{name} must be a probability in [0, 1], got {value!r}")
    return float(value)


class ByteFaults:
    """Per-byte drop and corruption (one flipped bit) with its own seeded RNG."""

    def __init__(self, drop_rate: float, corrupt_rate: float, rng: random.Random) -> None:
        self.drop_rate = drop_rate
        self.corrupt_rate = corrupt_rate
        self.rng = rng
        self.dropped = 0
        self.corrupted = 0

    def apply(self, data: bytes) -> bytes:
        """data after the line has had its way with it."""
        if not (self.drop_rate or self.corrupt_rate):
            return data
        out = bytearray()
        for byte in data:
            if self.drop_rate and self.rng.random() < self.drop_rate:
                self.dropped += 1
                continue
            if self.corrupt_rate and self.rng.random() < self.corrupt_rate:
                byte ^= 1 << self.rng.randrange(8)
                self.corrupted += 1
            out.append(byte)
        return bytes(out)


class EmulatorHandle:
    """The emulator running in real time on its own thread; a context manager.

    Hold `lock` to read or poke `emulator` from another thread (`replug(reset=True)`
    puts a new Emulator there; `power_cycle()` resets the board's firmware in place).
    Byte timing with `baud`: each byte takes 10/baud s; a window is handled when its last
    byte has arrived, and the answer leaves at line rate after that; the board's UART is
    set to the same rate, so a byte that arrives while an answer is still going out is
    held or overruns as on the board (unpaced: answers take no time, nothing overruns).
    Virtual time is origin + (monotonic now − monotonic start): no drift.
    A pty comes back from `replug` at the same /dev/pts/N once the host has closed the
    dead one (else at a new N; pass `link=` for a path that never changes).
    """

    def __init__(self, emulator: Emulator, endpoint: Endpoint, *, baud: int | None,
                 drop_rate: float, corrupt_rate: float, seed: int | None) -> None:
        if baud is not None and not (isinstance(baud, int) and baud > 0):
            raise ValueError(f"baud must be a positive int, got {baud!r}")
        self.emulator = emulator
        self.lock = threading.Lock()
        self._endpoint = endpoint
        self._baud = baud
        self._byte_s = 10.0 / baud if baud else 0.0
        emulator.set_line(baud)
        self.to_board = ByteFaults(_check_rate("drop_rate", drop_rate),
                                   _check_rate("corrupt_rate", corrupt_rate),
                                   random.Random(f"{seed}:host->board"))
        self.to_host = ByteFaults(drop_rate, corrupt_rate, random.Random(f"{seed}:board->host"))
        self._rx: collections.deque[tuple[float, bytes]] = collections.deque()
        self._tx: collections.deque[tuple[float, bytes]] = collections.deque()
        """Answers on their way out: (time the last byte is out, bytes)."""
        self._rx_free = self._tx_free = 0.0
        self._plugged = True
        self._commands: queue.Queue[tuple[Callable[[], None], threading.Event]] = queue.Queue()
        self._stopping = False
        self._wake_r, self._wake_w = os.pipe()
        self._origin_wall = time.monotonic()
        self._origin_virtual = emulator.now
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="p3dx-emulator", daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        """Where a host connects: a device path, the link, or socket://HOST:PORT."""
        return self._endpoint.url

    def set_faults(self, drop_rate: float | None = None, corrupt_rate: float | None = None) -> None:
        """Change the per-byte fault rates of both directions (None keeps a rate)."""
        for faults in (self.to_board, self.to_host):
            if drop_rate is not None:
                faults.drop_rate = _check_rate("drop_rate", drop_rate)
            if corrupt_rate is not None:
                faults.corrupt_rate = _check_rate("corrupt_rate", corrupt_rate)

    def unplug(self) -> None:
        """The cable goes away; the board keeps running (its watchdog will notice)."""
        self._call(self._do_unplug)

    def replug(self, reset: bool = False) -> None:
        """The cable comes back; reset=True: the board powered up afresh, in Config."""
        self._call(lambda: self._do_replug(reset))

    def power_cycle(self) -> None:
        """Reset the board (its reset button): firmware back to power-up, in Config, HAL tick
        from 0; the robot stays where it is and the port stays open. Thread-safe; this is
        what the server's demo mode calls (its `app.state.emulator` is this handle)."""
        self._call(self._do_power_cycle)

    def control(self, action: controls.BoardAction) -> dict[str, Any] | None:
        """Do a board action now (a button edge, a UART error, the battery, a dump) on the
        transport thread; thread-safe. The board's state for "dump"; ValueError if the board
        refuses it (nothing changed)."""
        outcome: list[Any] = []

        def run() -> None:
            self._pump(time.monotonic())
            try:
                with self.lock:
                    outcome.append(controls.apply(action, self.emulator))
            except ValueError as exc:
                outcome.append(exc)

        self._call(run)
        if not outcome:
            raise RuntimeError("the emulator thread did not answer")
        if isinstance(outcome[0], ValueError):
            raise outcome[0]
        return outcome[0]

    def close(self) -> None:
        """Stop the thread and close the port; idempotent."""
        if self._thread.is_alive():
            self._call(self._do_stop)
            self._thread.join(timeout=5.0)
        for fd in (self._wake_r, self._wake_w):
            with contextlib.suppress(OSError):
                os.close(fd)
        self._wake_r = self._wake_w = -1

    def __enter__(self) -> EmulatorHandle:
        return self

    def __exit__(self, kind: type[BaseException] | None, value: BaseException | None,
                 traceback: TracebackType | None) -> None:
        self.close()

    # --- the thread -------------------------------------------------------------------

    def _call(self, command: Callable[[], None]) -> None:
        """Run command on the transport thread and wait for it."""
        if not self._thread.is_alive():
            raise RuntimeError("the emulator handle is closed")
        done = threading.Event()
        self._commands.put((command, done))
        os.write(self._wake_w, b"\0")
        done.wait(timeout=5.0)

    def _do_unplug(self) -> None:
        if self._plugged:
            self._endpoint.unplug()
            self._plugged = False
            self._rx.clear()
            self._tx.clear()

    def _do_power_cycle(self) -> None:
        self._pump(time.monotonic())
        with self.lock:
            self.emulator.power_cycle()
            self.emulator.set_line(self._baud)

    def _do_replug(self, reset: bool) -> None:
        if reset:
            with self.lock:
                self.emulator = Emulator(self.emulator.config)
                self.emulator.set_line(self._baud)
                self._origin_wall = time.monotonic()
                self._origin_virtual = 0.0
        if not self._plugged:
            self._endpoint.replug()
            self._plugged = True

    def _do_stop(self) -> None:
        self._stopping = True

    def _run(self) -> None:
        """Wait for bytes or the next due time, then bring the model up to now."""
        try:
            while not self._stopping:
                while not self._commands.empty():
                    command, done = self._commands.get()
                    try:
                        command()
                    finally:
                        done.set()
                if self._stopping:
                    break
                fds = self._endpoint.fds() if self._plugged else []
                readable, _, _ = select.select([*fds, self._wake_r], [], [], self._timeout())
                now = time.monotonic()
                for fd in readable:
                    if fd == self._wake_r:
                        os.read(self._wake_r, 4096)
                    else:
                        self._receive(self._endpoint.read(fd), now)
                self._pump(time.monotonic())
        except BaseException as exc:  # kept for the owner to inspect
            self.error = exc
        finally:
            if self._plugged:
                self._endpoint.unplug()
                self._plugged = False
            while not self._commands.empty():
                self._commands.get()[1].set()

    def _timeout(self) -> float:
        """Seconds until a paced window completes or an answer is out, at most IDLE_WAKE_S.

        Only whole windows have an effect on the board, so the thread wakes when the byte
        that completes the current window is due, not for every byte.
        """
        now = time.monotonic()
        due = now + IDLE_WAKE_S
        completing = FRAME_SIZE - 1 - self.emulator.pending_bytes
        if len(self._rx) > completing:
            due = min(due, self._rx[completing][0])
        if self._tx:
            due = min(due, self._tx[0][0])
        free_at = self.emulator.line_free_at
        if free_at > self.emulator.now:  # an overrun's type-0 frame may be due then
            due = min(due, self._origin_wall + (free_at - self._origin_virtual))
        return max(0.0, due - now)

    def _receive(self, data: bytes, now: float) -> None:
        """Bytes from the host: faults, then arrival times at line rate."""
        data = self.to_board.apply(data)
        if not data:
            return
        if not self._byte_s:
            self._rx.append((now, data))
            return
        for byte in data:
            self._rx_free = max(self._rx_free, now) + self._byte_s
            self._rx.append((self._rx_free, bytes((byte,))))

    def _pump(self, now: float) -> None:
        """Feed every byte that has arrived, at its arrival time; advance the model to now."""
        with self.lock:
            while self._rx and self._rx[0][0] <= now:
                arrived, chunk = self._rx.popleft()
                self._transmit(self._advance_to(arrived), arrived)
                self._transmit(self.emulator.feed(chunk), arrived)
            self._transmit(self._advance_to(now), now)
        if self._tx:
            out = bytearray()
            while self._tx and self._tx[0][0] <= now:
                out += self._tx.popleft()[1]
            if out and self._plugged:
                self._endpoint.write(bytes(out))

    def _advance_to(self, wall: float) -> bytes:
        """Run the model up to the virtual time that corresponds to wall-clock time wall."""
        target = self._origin_virtual + (wall - self._origin_wall)
        step = target - self.emulator.now
        return self.emulator.advance(step) if step > 0 else b""

    def _transmit(self, data: bytes, produced: float) -> None:
        """Board → host: faults, then either straight out or queued at line rate."""
        if not data or not self._plugged:
            return
        data = self.to_host.apply(data)
        if not self._byte_s:
            self._endpoint.write(data)
            return
        latency = self.emulator.hardware.uart.latency_ns / 1e9  # the handler, before bit one
        self._tx_free = max(self._tx_free, produced + latency) + self._byte_s * len(data)
        self._tx.append((self._tx_free, data))


def serve_pty(emulator: Emulator | None = None, *, link: str | None = None,
              baud: int | None = None, drop_rate: float = 0.0, corrupt_rate: float = 0.0,
              seed: int | None = None) -> EmulatorHandle:
    """Serve the board on a new raw pty (url = its /dev/pts path, or link if given)."""
    _check_rate("drop_rate", drop_rate)
    _check_rate("corrupt_rate", corrupt_rate)
    endpoint = PtyEndpoint(link)
    return EmulatorHandle(emulator or Emulator(), endpoint, baud=baud, drop_rate=drop_rate,
                          corrupt_rate=corrupt_rate, seed=seed)


def serve_tcp(host: str = "127.0.0.1", port: int = 0, emulator: Emulator | None = None, *,
              baud: int | None = None, drop_rate: float = 0.0, corrupt_rate: float = 0.0,
              seed: int | None = None) -> EmulatorHandle:
    """Serve the board on a TCP listener (url = socket://HOST:PORT, the real port if 0)."""
    _check_rate("drop_rate", drop_rate)
    _check_rate("corrupt_rate", corrupt_rate)
    endpoint = TcpEndpoint(host, port)
    return EmulatorHandle(emulator or Emulator(), endpoint, baud=baud, drop_rate=drop_rate,
                          corrupt_rate=corrupt_rate, seed=seed)
