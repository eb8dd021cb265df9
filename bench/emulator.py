"""Emulator speed: simulated seconds per wall second in virtual time; control-loop jitter live.

Virtual time: the board drives (Run, demo gains, a turning setpoint) while `advance` runs
as fast as it can, in the same step sizes the real-time transport would use and in one go.
Real time: the emulator behind `serve_pty` runs its 1464.84 Hz loop against the wall clock,
in batches (one `advance` per wake-up, never a sleep per tick); each control tick is stamped
with `time.perf_counter()` and compared with the ideal grid, and the process's CPU time over
the window gives the emulator's share of a core.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import serial

from emulator import DEMO_PROFILE_PATH, Emulator, EmulatorConfig, load_profile
from emulator.transport import serve_pty
from protocol import FRAME_SIZE, Message, ModeChangeRun, RunGetStatus, RunSetVelocity, encode

from .common import Row, percentile


def _driving_board(config: EmulatorConfig | None = None) -> Emulator:
    """A board configured with the demo profile, in Run, told to drive a curve."""
    board = Emulator(config or EmulatorConfig(watchdog_ms=600_000))
    try:
        profile = load_profile(DEMO_PROFILE_PATH)
        requests: list[Message] = [profile.robot, profile.pid, profile.led]
    except OSError:  # no demo profile: the firmware's defaults still run the same loop
        requests = []
    for request in [*requests, ModeChangeRun(), RunSetVelocity(0.4, 0.5)]:
        board.feed(encode(request))
        board.settle()  # the whole answer is out before the next request
    return board


def virtual_speed(sim_seconds: float, step: float, config: EmulatorConfig | None = None,
                  clock: Callable[[], float] = time.perf_counter) -> float:
    """Simulated seconds per second of `clock` (wall, or CPU), advancing in steps of `step` s."""
    board = _driving_board(config)
    steps = max(1, round(sim_seconds / step))
    start = clock()
    for _ in range(steps):
        board.advance(step)
    return steps * step / (clock() - start)


def tick_stamps(seconds: float) -> tuple[list[float], float]:
    """perf_counter stamps of every control tick of a live emulator over `seconds`, and the
    process's CPU seconds per wall second meanwhile (emulator thread + a 50 Hz host)."""
    board = _driving_board()
    stamps: list[float] = []
    control_tick = board.firmware.control_tick

    def stamped(now_ms: int) -> None:
        stamps.append(time.perf_counter())
        control_tick(now_ms)

    board.firmware.control_tick = stamped  # type: ignore[method-assign]
    with serve_pty(board) as handle, serial.serial_for_url(handle.url, timeout=1.0) as port:
        start, cpu = time.perf_counter(), time.process_time()
        end = start + seconds
        while time.perf_counter() < end:  # a host polling at 50 Hz, as the server does
            port.write(encode(RunGetStatus()))
            port.read(FRAME_SIZE)
            time.sleep(0.02)
        share = (time.process_time() - cpu) / (time.perf_counter() - start)
    return stamps, share


def run(quick: bool = False) -> list[Row]:
    """Item 7 of the issue; quick=True takes about a second."""
    sim = 2.0 if quick else 60.0
    rows = []
    for step, label in ((0.001, "1 ms steps"), (0.005, "5 ms steps"), (sim, "one advance()")):
        rows.append(Row(f"virtual time, {label}", virtual_speed(sim, step), "sim s / wall s",
                        "1465 Hz control loop, physics, watchdog, LED"))
    noisy = EmulatorConfig(watchdog_ms=600_000, slip_noise=0.02, seed=1)
    rows.append(Row("virtual time, 1 ms steps, slip noise on", virtual_speed(sim, 0.001, noisy),
                    "sim s / wall s"))
    cpu_speed = virtual_speed(sim, 0.005, clock=time.process_time)
    rows.append(Row("control-loop share of one core in real time", 1.0 / cpu_speed,
                    "fraction", "CPU s per sim s in 5 ms steps (the transport's wake-up)"))
    stamps, cpu_share = tick_stamps(1.0 if quick else 20.0)
    if len(stamps) < 3:
        raise RuntimeError("bench: the live emulator ran fewer than 3 control ticks")
    period = 1.0 / EmulatorConfig().control_hz
    lateness = [s - (stamps[0] + k * period) for k, s in enumerate(stamps)]
    base = min(lateness)
    lateness = [late - base for late in lateness]
    elapsed = stamps[-1] - stamps[0]
    rows += [
        Row("real time: control ticks per wall second", (len(stamps) - 1) / elapsed, "Hz",
            "should be 1464.84"),
        Row("real time: process CPU per wall second", cpu_share, "fraction",
            "emulator thread + a 50 Hz polling host"),
        Row("real time: tick lateness vs the ideal grid p99", percentile(lateness, 99) * 1e3,
            "ms", "ticks run in batches per wake-up (≤ 5 ms); drift-free if bounded"),
        Row("real time: tick lateness max", max(lateness) * 1e3, "ms"),
    ]
    return rows
