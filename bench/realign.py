"""Misalignment on the real board's line timing: heal time for 1..5 stray bytes, and how long
an e-stop asked for during the realignment takes to be answered, as ratios of one exchange.

A `RobotLink` (the server's link thread, no app) polls an emulated board at 50 Hz over a
pty paced at 115200 baud; stray bytes are fed to the board's UART between two polls. The
exchange time is the median round trip of a status request on the same line in the same run.
"""

from __future__ import annotations

import statistics
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future

from emulator import Emulator, EmulatorConfig
from emulator.transport import EmulatorHandle, serve_pty
from p3dx_web.link.robot_link import RobotLink
from p3dx_web.safety.mode import RobotMode
from p3dx_web.safety.model import BoardModel
from protocol import (
    EmergencyBegin,
    EmergencyEnd,
    FrameReader,
    ModeChangeRun,
    Request,
    Response,
    Result,
    RunGetStatus,
    RunSetVelocity,
)

from .common import Row
from .rig import wait_for

BAUD = 115200
STATUS = (RunGetStatus, RunSetVelocity)


class Watch:
    """A `LinkObserver`: the monotonic time of each answer; fires the e-stop at the first
    Error_UART_Crc answer read off the wire."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.answers: list[tuple[float, Request, Response]] = []
        self.on_crc_error: list[Callable[[], None]] = []
        """Callables run once (link thread) at the next Error_UART_Crc answer."""
        self._reader = FrameReader()

    def on_exchange(self, request: Request, answer: Response | None, stamp: float) -> None:
        """Log the answer (the last of a request's sends)."""
        if answer is not None:
            with self.lock:
                self.answers.append((time.monotonic(), request, answer))

    def on_wire(self, direction: str, data: bytes) -> None:
        """Run what waits for an Error_UART_Crc answer when one is read (any send's)."""
        if direction != "rx":
            return
        crc_error = any(isinstance(m, Response) and m.result == Result.Error_UART_Crc
                        for m in self._reader.feed(data))
        waiting: list[Callable[[], None]] = []
        if crc_error:
            with self.lock:
                waiting, self.on_crc_error = self.on_crc_error, []
        for call in waiting:
            call()

    def first_ok_status_after(self, start: float) -> float | None:
        """Monotonic time of the first Ok status answer after start."""
        with self.lock:
            for when, request, answer in self.answers:
                if when > start and isinstance(request, STATUS) and answer.result == Result.Ok:
                    return when
        return None

    def on_state(self) -> None:
        """Not needed here."""

    def on_unsolicited(self, event: object) -> None:
        """Not needed here."""



def _link(handle: EmulatorHandle) -> tuple[RobotLink, Watch]:
    link = RobotLink(handle.url, BoardModel([]), poll_hz=50.0, baudrate=BAUD)
    watch = Watch()
    link.observer = watch
    link.start()
    wait_for(lambda: link.ready and link.mode is not RobotMode.UNKNOWN, 10.0)
    link.submit(ModeChangeRun()).result(timeout=5.0)
    wait_for(lambda: link.mode is RobotMode.RUN, 5.0)
    return link, watch


def _stray(handle: EmulatorHandle, count: int) -> None:
    with handle.lock:
        handle.emulator.feed(b"\x00" * count)


def exchange_time(link: RobotLink, seconds: float) -> float:
    """Seconds of one status exchange: the link's smoothed RTT after polling for seconds."""
    time.sleep(seconds)
    if link.stats.rtt_ms is None:
        raise RuntimeError("bench: no exchange measured")
    return link.stats.rtt_ms / 1000.0


def heal_time(link: RobotLink, watch: Watch, handle: EmulatorHandle, count: int) -> float:
    """Seconds from count stray bytes to the next Ok status answer."""
    time.sleep(0.05)
    start = time.monotonic()
    _stray(handle, count)
    end = wait_for(lambda: watch.first_ok_status_after(start), 5.0)
    return float(end) - start


def estop_delay(link: RobotLink, watch: Watch, handle: EmulatorHandle, *,
                at_crc_error: bool) -> float:
    """Seconds from asking for Emergency_Begin (with the stray byte, or at the first CRC
    error it draws) to its Ok answer; the board is put back in Run afterwards."""
    time.sleep(0.05)
    asked: list[float] = []
    done: list[Future[Response]] = []

    model = link.supervisor
    assert isinstance(model, BoardModel)

    def ask() -> None:  # as the controller does: the latch first, then the frame
        asked.append(time.monotonic())
        model.latch_by("bench")
        done.append(link.submit(EmergencyBegin(), urgent=True))

    if at_crc_error:
        with watch.lock:
            watch.on_crc_error = [ask]
    _stray(handle, 1)
    if not at_crc_error:
        ask()
    wait_for(lambda: bool(done), 5.0)
    answer = done[0].result(timeout=5.0)
    end = time.monotonic()
    if answer.result != Result.Ok:
        raise RuntimeError(f"bench: the e-stop drew {answer.result!r}")
    model.arm_release()
    link.submit(EmergencyEnd(), urgent=True).result(timeout=5.0)
    link.submit(RunSetVelocity(0.0, 0.0), urgent=True).result(timeout=5.0)
    return end - asked[0]


def run(quick: bool = False) -> list[Row]:
    """Heal and e-stop figures; quick=True does one round of each."""
    rounds = 1 if quick else 7
    rows: list[Row] = []
    with serve_pty(Emulator(EmulatorConfig(watchdog_ms=600_000)), baud=BAUD) as handle:
        link, watch = _link(handle)
        try:
            exchange = exchange_time(link, 0.5 if quick else 2.0)
            rows.append(Row("one status exchange (paced 115200, pty)", exchange * 1000, "ms",
                            "baseline: the link's smoothed RTT"))
            for count in range(1, 6):
                heals = [heal_time(link, watch, handle, count) for _ in range(rounds)]
                fillers = link.stats.last_realign_fillers if count == 1 else 0
                rows += [
                    Row(f"heal, {count} stray byte(s): median", statistics.median(heals) * 1000,
                        "ms", f"{fillers} filler(s); from the bytes to the next Ok status, "
                        "the wait for the next 50 Hz poll included"),
                    Row(f"heal, {count} stray byte(s): max", max(heals) * 1000, "ms",
                        "target ≤ 100"),
                    Row(f"heal, {count} stray byte(s): median / exchange",
                        statistics.median(heals) / exchange, "ratio", ""),
                ]
            for at_crc, what in ((False, "with the stray byte"), (True, "at its first CRC error")):
                delays = [estop_delay(link, watch, handle, at_crc_error=at_crc)
                          for _ in range(rounds)]
                rows += [
                    Row(f"e-stop asked {what}: answered after, median",
                        statistics.median(delays) * 1000, "ms", "Ok read back: it reached the "
                        "board about half an exchange earlier"),
                    Row(f"e-stop asked {what}: answered after, max", max(delays) * 1000, "ms",
                        "target ≤ 100"),
                    Row(f"e-stop asked {what}: median / exchange",
                        statistics.median(delays) / exchange, "ratio", ""),
                ]
        finally:
            link.close()
    return rows
