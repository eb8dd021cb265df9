"""Link efficiency: `RobotLink` exchanges/s over a pty vs a bare pyserial loop, and vs 115200 baud.

Both sides talk to the same emulator (`serve_pty`) in the same run, taking turns, so the
ratio cancels the machine's speed. Unpaced, the pty moves bytes as fast as it can; paced,
the emulator's transport holds each byte for its 10 bit times at 115200 baud.
"""

from __future__ import annotations

import contextlib
import statistics
import time

import serial

from emulator import Emulator, EmulatorConfig
from emulator.transport import EmulatorHandle, serve_pty
from p3dx_web.core.settings import Settings
from p3dx_web.link.robot_link import LinkTimeout, RobotLink
from p3dx_web.safety.mode import RobotMode
from p3dx_web.safety.model import BoardModel
from protocol import FRAME_SIZE, ModeChangeRun, RunGetStatus, encode

from .common import Row
from .rig import wait_for

BAUD = 115200
FRAME_SECONDS = FRAME_SIZE * 10 / BAUD
THEORETICAL_EXCHANGES = 1.0 / (2 * FRAME_SECONDS)
UNLIMITED_POLL_HZ = 1e6
"""A poll period of 1 µs: the link thread polls back to back, as fast as answers come."""


def _board() -> Emulator:
    """An emulator that stays in Run for the whole run (no watchdog trip between turns)."""
    return Emulator(EmulatorConfig(watchdog_ms=600_000))


def bare_loop_rate(url: str, seconds: float) -> float:
    """The simplest host: write 41 bytes, read 41 bytes, repeat; exchanges per second."""
    frame = encode(RunGetStatus())
    with serial.serial_for_url(url, baudrate=BAUD, timeout=1.0) as port:
        port.write(encode(ModeChangeRun()))
        port.read(FRAME_SIZE)
        count = 0
        start = time.perf_counter()
        end = start + seconds
        while True:
            port.write(frame)
            if len(port.read(FRAME_SIZE)) != FRAME_SIZE:
                raise RuntimeError("bench: the emulator did not answer the bare loop")
            count += 1
            now = time.perf_counter()
            if now >= end:
                return count / (now - start)


def _running_link(url: str, poll_hz: float) -> RobotLink:
    """A started RobotLink with the board in Run."""
    link = RobotLink(url, BoardModel([]), poll_hz=poll_hz)
    link.start()
    wait_for(lambda: link.ready, what="link up")
    for _ in range(3):  # a loaded machine may miss the 50 ms transaction timeout once
        if link.mode is RobotMode.RUN:
            break
        with contextlib.suppress(LinkTimeout):
            link.submit(ModeChangeRun()).result(timeout=5.0)
    wait_for(lambda: link.mode is RobotMode.RUN, what="Run mode")
    return link


def link_poll_rate(url: str, seconds: float, poll_hz: float = UNLIMITED_POLL_HZ
                   ) -> tuple[float, float, int]:
    """RobotLink polling Run_GetStatus on its own thread: (answers/s, mean RTT ms, timeouts)."""
    link = _running_link(url, poll_hz)
    try:
        rx0, timeouts0 = link.stats.rx_frames, link.stats.timeouts
        start = time.perf_counter()
        time.sleep(seconds)
        rx1, timeouts1 = link.stats.rx_frames, link.stats.timeouts
        elapsed = time.perf_counter() - start
        rtt = link.stats.rtt_ms or float("nan")
    finally:
        link.close()
    return (rx1 - rx0) / elapsed, rtt, timeouts1 - timeouts0


def link_submit_rate(url: str, seconds: float) -> tuple[float, int]:
    """Another thread submits Run_GetStatus and waits for each Future: (answers/s, timeouts)."""
    link = _running_link(url, poll_hz=1.0)
    try:
        count = timeouts = 0
        start = time.perf_counter()
        end = start + seconds
        while True:
            try:
                link.submit(RunGetStatus()).result(timeout=5.0)
                count += 1
            except LinkTimeout:
                timeouts += 1
            now = time.perf_counter()
            if now >= end:
                return count / (now - start), timeouts
    finally:
        link.close()


def _turns(handle: EmulatorHandle, seconds: float, rounds: int
           ) -> tuple[list[float], list[tuple[float, int]], list[tuple[float, float, int]]]:
    """bare, submit and poll measurements taken in turns against one emulator."""
    bare, submit, poll = [], [], []
    for _ in range(rounds):
        bare.append(bare_loop_rate(handle.url, seconds))
        poll.append(link_poll_rate(handle.url, seconds))
        submit.append(link_submit_rate(handle.url, seconds))
    return bare, submit, poll


def run(quick: bool = False) -> list[Row]:
    """Items 2 and 3 of the issue; quick=True runs about a second per link."""
    seconds, rounds = (0.25, 1) if quick else (3.0, 3)
    rows: list[Row] = []
    with serve_pty(_board()) as handle:
        bare, submit, poll = _turns(handle, seconds, rounds)
    bare_rate = statistics.median(bare)
    poll_rate = statistics.median(p[0] for p in poll)
    submit_rate = statistics.median(s[0] for s in submit)
    rows += [
        Row("unpaced: bare pyserial write-41/read-41", bare_rate, "exchanges/s", "baseline"),
        Row("unpaced: RobotLink polling (link thread)", poll_rate, "exchanges/s",
            f"timeouts {sum(p[2] for p in poll)}"),
        Row("unpaced: RobotLink / bare loop", poll_rate / bare_rate, "ratio", "target ≥ 0.8"),
        Row("unpaced: RobotLink submit+Future from another thread", submit_rate, "exchanges/s",
            f"timeouts {sum(s[1] for s in submit)}"),
        Row("unpaced: submit+Future / bare loop", submit_rate / bare_rate, "ratio",
            "adds a thread hand-off per exchange"),
    ]
    with serve_pty(_board(), baud=BAUD) as handle:
        paced_bare, _, paced_poll = _turns(handle, seconds, rounds)
        default_hz = Settings.model_fields["poll_hz"].default
        default_rate, default_rtt, _ = link_poll_rate(handle.url, max(seconds, 1.0), default_hz)
    paced_rate = statistics.median(p[0] for p in paced_poll)
    paced_rtt = statistics.median(p[1] for p in paced_poll)
    rows += [
        Row("paced 115200: theoretical 1 / (2 × 3.559 ms)", THEORETICAL_EXCHANGES, "exchanges/s"),
        Row("paced 115200: bare pyserial loop", statistics.median(paced_bare), "exchanges/s"),
        Row("paced 115200: RobotLink polling", paced_rate, "exchanges/s",
            f"timeouts {sum(p[2] for p in paced_poll)}"),
        Row("paced 115200: RobotLink / theoretical", paced_rate / THEORETICAL_EXCHANGES, "ratio",
            "target ≥ 0.9"),
        Row("paced 115200: bare loop / theoretical",
            statistics.median(paced_bare) / THEORETICAL_EXCHANGES, "ratio",
            "what the emulated line gives the simplest host"),
        Row("paced 115200: RobotLink / bare loop", paced_rate / statistics.median(paced_bare),
            "ratio", "the link's own share of the shortfall"),
        Row("paced 115200: RobotLink round trip (EWMA)", paced_rtt, "ms",
            f"2 frames on the wire = {2e3 * FRAME_SECONDS:.2f} ms"),
        Row(f"paced 115200: exchanges at the default poll ({default_hz:g} Hz)", default_rate,
            "exchanges/s", f"RTT {default_rtt:.2f} ms"),
        Row("paced 115200: link utilisation at the default poll",
            default_rate / THEORETICAL_EXCHANGES, "fraction",
            "share of the request/response capacity used; the rest is free for commands"),
    ]
    return rows
