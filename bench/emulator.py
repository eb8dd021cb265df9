"""Emulator speed: simulated seconds per wall second in virtual time; control-loop jitter live.

Virtual time: the board drives (Run, demo gains, a turning setpoint) while `advance` runs
as fast as it can, in the same step sizes the real-time transport would use and in one go.
Real time: the emulator behind `serve_pty` runs its 100 Hz loop against the wall clock; each
control tick is stamped with `time.perf_counter()` and compared with the ideal 10 ms grid.
"""

from __future__ import annotations

import itertools
import time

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
    return board


def virtual_speed(sim_seconds: float, step: float, config: EmulatorConfig | None = None
                  ) -> float:
    """Simulated seconds per wall second, advancing in steps of `step` s."""
    board = _driving_board(config)
    steps = max(1, round(sim_seconds / step))
    start = time.perf_counter()
    for _ in range(steps):
        board.advance(step)
    return steps * step / (time.perf_counter() - start)


def tick_stamps(seconds: float) -> list[float]:
    """perf_counter stamps of every control tick of a live emulator over `seconds`."""
    board = _driving_board()
    stamps: list[float] = []
    control_tick = board.firmware.control_tick

    def stamped(now_ms: int) -> None:
        stamps.append(time.perf_counter())
        control_tick(now_ms)

    board.firmware.control_tick = stamped  # type: ignore[method-assign]
    with serve_pty(board) as handle, serial.serial_for_url(handle.url, timeout=1.0) as port:
        end = time.perf_counter() + seconds
        while time.perf_counter() < end:  # a host polling at 50 Hz, as the server does
            port.write(encode(RunGetStatus()))
            port.read(FRAME_SIZE)
            time.sleep(0.02)
    return stamps


def run(quick: bool = False) -> list[Row]:
    """Item 7 of the issue; quick=True takes about a second."""
    sim = 2.0 if quick else 60.0
    rows = []
    for step, label in ((0.001, "1 ms steps"), (0.01, "10 ms steps"), (sim, "one advance()")):
        rows.append(Row(f"virtual time, {label}", virtual_speed(sim, step), "sim s / wall s",
                        "100 Hz control loop, physics, watchdog, LED"))
    noisy = EmulatorConfig(watchdog_ms=600_000, slip_noise=0.02, seed=1)
    rows.append(Row("virtual time, 1 ms steps, slip noise on", virtual_speed(sim, 0.001, noisy),
                    "sim s / wall s"))
    ticks = rows[1].value * 100.0
    rows.append(Row("control-loop share of one core in real time", 100.0 / ticks, "fraction",
                    "1 / (virtual speed in 10 ms steps)"))
    stamps = tick_stamps(1.0 if quick else 20.0)
    if len(stamps) < 3:
        raise RuntimeError("bench: the live emulator ran fewer than 3 control ticks")
    period = 0.01
    intervals = [b - a for a, b in itertools.pairwise(stamps)]
    lateness = [s - (stamps[0] + k * period) for k, s in enumerate(stamps)]
    base = min(lateness)
    lateness = [late - base for late in lateness]
    elapsed = stamps[-1] - stamps[0]
    rows += [
        Row("real time: control ticks per wall second", (len(stamps) - 1) / elapsed, "Hz",
            "should be 100"),
        Row("real time: tick interval p50", percentile(intervals, 50) * 1e3, "ms", "ideal 10"),
        Row("real time: |tick interval − 10 ms| p99",
            percentile([abs(i - period) for i in intervals], 99) * 1e3, "ms", "jitter"),
        Row("real time: tick interval max", max(intervals) * 1e3, "ms"),
        Row("real time: tick lateness vs the ideal grid p99", percentile(lateness, 99) * 1e3,
            "ms", "drift-free if this stays bounded"),
    ]
    return rows
