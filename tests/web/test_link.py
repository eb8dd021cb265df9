"""RobotLink on its own: a TCP URL, a damaged line, and unsolicited fault frames."""

from __future__ import annotations

import contextlib
import time
from collections.abc import Iterator

import pytest

from emulator import DEMO_PROFILE_PATH, Emulator, EmulatorConfig
from emulator.transport import EmulatorHandle, serve_pty, serve_tcp
from p3dx_web.control.profile import load_requests
from p3dx_web.core.types import Twist
from p3dx_web.link.robot_link import LinkClosed, LinkTimeout, RobotLink
from p3dx_web.link.wire import LinkEvent
from p3dx_web.safety.mode import STATUS_TYPES, RobotMode
from p3dx_web.safety.model import BoardModel
from protocol import ModeChangeRun, Request, Response, Result

from .conftest import wait_for


class StatusLog:
    """A `LinkObserver` that keeps every Ok status answer and ignores the rest."""

    def __init__(self, statuses: list[Response]) -> None:
        self.statuses = statuses

    def on_exchange(self, request: Request, answer: Response | None, stamp: float) -> None:
        if answer is not None and answer.result == Result.Ok and request.type in STATUS_TYPES:
            self.statuses.append(answer)

    def on_state(self) -> None:
        pass

    def on_unsolicited(self, event: LinkEvent) -> None:
        pass

    def on_wire(self, direction: str, data: bytes) -> None:
        pass


@pytest.fixture
def tcp_board() -> Iterator[EmulatorHandle]:
    handle = serve_tcp(emulator=Emulator(EmulatorConfig(watchdog_ms=2000)))
    yield handle
    handle.close()


def started(url: str) -> RobotLink:
    link = RobotLink(url, BoardModel(load_requests(DEMO_PROFILE_PATH)))
    link.start()
    wait_for(lambda: link.ready, what="link up")
    return link


def test_tcp_url_learns_config_and_pushes_the_profile(tcp_board: EmulatorHandle) -> None:
    assert tcp_board.url.startswith("socket://127.0.0.1:")
    link = started(tcp_board.url)
    try:
        assert link.mode is RobotMode.CONFIG
        answer = link.submit(ModeChangeRun()).result(timeout=5)
        assert answer.result == Result.Ok and link.mode is RobotMode.RUN
        statuses: list[Response] = []
        link.observer = StatusLog(statuses)
        link.set_velocity(Twist(0.2, 0.0)).result(timeout=5)
        wait_for(lambda: len(statuses) > 5, what="polls")
    finally:
        link.close()
    assert tcp_board.emulator.setpoints == (0.0, 0.0)  # close() commanded zero in Run
    assert link.submit(ModeChangeRun()).exception(timeout=1).__class__ is LinkClosed


def enter_run(link: RobotLink) -> None:
    """ModeChange_Run until the link believes Run (a request may be lost on a damaged line)."""
    for _ in range(20):
        with contextlib.suppress(LinkTimeout):
            link.submit(ModeChangeRun()).result(timeout=5)
        if link.mode is RobotMode.RUN:
            return
    raise AssertionError(f"never reached Run; mode {link.mode}")


def test_damaged_line_is_counted_and_the_link_keeps_going() -> None:
    handle = serve_pty(drop_rate=0.002, corrupt_rate=0.002, seed=7)
    link = started(handle.url)
    try:
        enter_run(link)
        wait_for(lambda: link.stats.timeouts + link.stats.crc_errors >= 3, timeout=30,
                 what="some damage")
        before = link.stats.rx_frames
        time.sleep(0.3)
        assert link.stats.rx_frames > before
        handle.set_faults(drop_rate=0.0, corrupt_rate=0.0)
        wait_for(lambda: link.mode is RobotMode.RUN, timeout=10, what="run after the damage")
    finally:
        link.close()
        handle.close()
    assert link.stats.tx_frames > link.stats.timeouts


def test_unsolicited_fault_frame_is_counted_not_taken_as_an_answer() -> None:
    # The stock firmware never sends it (firmware.md item 9); a fixed one does.
    board = serve_tcp(emulator=Emulator(EmulatorConfig(watchdog_ms=2000, firmware="fixed")))
    link = started(board.url)
    try:
        link.submit(ModeChangeRun()).result(timeout=5)
        with board.lock:
            board.emulator.trigger_motor_fault()
        wait_for(lambda: link.stats.faults == 1, what="the fault frame")
        assert link.connected
    finally:
        link.close()
        board.close()
