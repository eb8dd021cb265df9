"""Fault scenarios on a running app + emulator, shared by the tests and `figures.py`.

Each drives one fault through the real emulator and returns what happened (counts and
times); the tests assert on it, the figures script prints it.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from fastapi.testclient import TestClient

from emulator.transport import EmulatorHandle
from p3dx_web.control.controller import RobotController
from p3dx_web.core import events
from protocol import MessageType, Request, Response, Result
from tests.reliability.faults import ProducedFrames
from tests.web.conftest import controller_of, wait_for


@dataclass
class AnswerLog:
    """A bus listener: every answer the link accepted, with the monotonic time it was told."""

    answers: list[tuple[float, Request, Response]] = field(default_factory=list)
    accepts: tuple[type[events.Event], ...] = (events.Exchange,)

    def on_event(self, event: events.Event) -> None:
        """Log an answered exchange."""
        assert isinstance(event, events.Exchange)
        if event.answer is not None:
            self.answers.append((time.monotonic(), event.request, event.answer))

    def stop(self) -> None:
        """Nothing to release."""

    def first_ok_status_after(self, start: float) -> float | None:
        """Time of the first Ok status answer after start."""
        for stamp, request, answer in list(self.answers):
            status = request.type in (MessageType.Run_GetStatus, MessageType.Run_SetVelocity)
            if stamp > start and status and answer.result == Result.Ok:
                return stamp
        return None


@dataclass
class PoseLog:
    """A bus listener: the board's (x, y) in every odometry message (`firmware`: what the
    board sent; `pose` is the server's own estimate)."""

    poses: list[tuple[float, float]]
    accepts: tuple[type[events.Event], ...] = (events.Odometry,)

    def on_event(self, event: events.Event) -> None:
        """Log the board's position as the message carries it."""
        assert isinstance(event, events.Odometry)
        pose = event.message["firmware"]
        self.poses.append((pose["x"], pose["y"]))

    def stop(self) -> None:
        """Nothing to release."""


def logged(client: TestClient) -> tuple[RobotController, AnswerLog]:
    """The app's controller, and a log of every answer its link accepts from now on."""
    controller = controller_of(client)
    log = AnswerLog()
    controller.bus.add_listener(log)
    return controller, log


def to_run(client: TestClient) -> None:
    """Into Run over the API (asserting the firmware said Ok)."""
    response = client.post("/api/mode", json={"mode": "run"})
    assert response.status_code == 200, response.text


def truth_mode(board: EmulatorHandle) -> str:
    """The firmware's real mode, as the API spells modes."""
    with board.lock:
        return board.emulator.mode.name.lower()


@dataclass
class DamageRun:
    """One window of line damage: what the line did and what the server let through."""

    injected: int
    exchanged: int
    accepted_not_produced: int
    poses_not_produced: int
    stats: dict[str, Any]


def damage_window(client: TestClient, board: EmulatorHandle, produced: ProducedFrames,
                  set_rate: Callable[[float], None], rate: float, enough: Callable[[], bool],
                  timeout: float = 20.0) -> DamageRun:
    """Damage the line at rate until enough() says so, then clean it and let the link settle."""
    controller, log = logged(client)
    poses: list[tuple[float, float]] = []
    controller.bus.add_listener(PoseLog(poses))
    tx_before = controller.link.stats.tx_frames
    set_rate(rate)
    try:
        wait_for(enough, timeout=timeout, what="damage on the line")
    finally:
        set_rate(0.0)
    wait_for(lambda: controller.mode.value == "run" and truth_mode(board) == "run",
             timeout=10.0, what="run after the damage")
    settled = time.monotonic()
    wait_for(lambda: log.first_ok_status_after(settled), what="clean status after the damage")
    positions = produced.positions()
    injected = sum(f.dropped + f.corrupted for f in (board.to_board, board.to_host))
    return DamageRun(
        injected=injected,
        exchanged=controller.link.stats.tx_frames - tx_before,
        accepted_not_produced=sum(not produced.produced(a) for _, _, a in list(log.answers)),
        poses_not_produced=sum(p not in positions for p in list(poses)),
        stats=client.get("/api/state").json()["link"],
    )


@dataclass
class Recovery:
    """How the link came back from one fault."""

    seconds: float
    realigns: int
    fillers: int


def misalignment(client: TestClient, board: EmulatorHandle,
                 inject: Callable[[EmulatorHandle], Any]) -> Recovery:
    """In Run, misalign the board's window once; time until an Ok status answer after realigning."""
    controller, log = logged(client)
    stats = controller.link.stats
    realigns = stats.realigns
    start = time.monotonic()
    inject(board)
    wait_for(lambda: stats.realigns > realigns, what="a realignment")
    realigned = time.monotonic()
    end = wait_for(lambda: log.first_ok_status_after(realigned), what="status after realigning")
    return Recovery(end - start, stats.realigns - realigns, stats.last_realign_fillers)


@dataclass
class Replug:
    """What an unplug/replug cycle looked like from the server."""

    down_after: float
    back_after: float
    open_failures: int
    unplugged_for: float
    while_down: dict[str, int]
    first_frames: list[Any]


def unplug_replug(client: TestClient, board: EmulatorHandle, *, reset: bool,
                  hold: float = 1.0) -> Replug:
    """Unplug, probe the API while down, replug after hold s; wait until the mode is known."""
    controller = controller_of(client)
    link = controller.link
    failures = link.stats.open_failures
    start = time.monotonic()
    board.unplug()
    wait_for(lambda: not link.connected, what="link down")
    down = time.monotonic()
    while_down = {
        "mode": client.post("/api/mode", json={"mode": "config"}).status_code,
        "velocity": client.post("/api/velocity", json={"linear": 0.1, "angular": 0}).status_code,
        "state": client.get("/api/state").status_code,
    }
    time.sleep(max(0.0, hold - (time.monotonic() - down)))
    unplugged_for = time.monotonic() - start
    opens = link.stats.open_failures - failures
    with board.lock:
        mark = 0 if reset else len(board.emulator.received)
    replugged = time.monotonic()
    board.replug(reset=reset)
    wait_for(lambda: link.ready and controller.mode.value != "unknown", timeout=10.0,
             what="link back with the mode known")
    back = time.monotonic()
    with board.lock:
        frames = [f.message for f in list(board.emulator.received)[mark:] if f.message]
    return Replug(down - start, back - replugged, opens, unplugged_for, while_down, frames)


def backoff_attempts_bound(seconds: float, first: float = 0.05, cap: float = 1.0) -> int:
    """Most reopen attempts the link's backoff (first, doubling, capped) allows in seconds."""
    attempts, waited, wait = 1, 0.0, first
    while waited < seconds:
        waited += wait
        attempts += 1
        wait = min(wait * 2.0, cap)
    return attempts


@contextlib.contextmanager
def hung(board: EmulatorHandle) -> Any:
    """The board hangs for the block: its thread waits on the lock, nothing is read or sent."""
    with board.lock:
        yield
