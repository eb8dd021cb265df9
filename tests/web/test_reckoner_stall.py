"""The host reckoner's repeated-count correction against the stalling board, in virtual time.

The faithful emulator (115200 baud: every answer stalls the control loop and the HAL clock)
polled at 20, 50 and 100 Hz; the reckoner's distance is judged against the physics.
"""

from __future__ import annotations

import random

import pytest

from emulator import Emulator, EmulatorConfig, load_profile
from emulator.robot_profile import Profile
from p3dx_web.odometry.reckoner import CONTROL_HZ, DeadReckoner, Geometry
from protocol import (
    ModeChangeRun,
    Response,
    RunGetStatus,
    RunSetVelocity,
    decode,
    encode,
)


def exchange(emulator: Emulator, request: bytes) -> Response:
    """One request, its whole answer (the host waits for it, as the server does)."""
    answer = decode(emulator.feed(request) + emulator.settle())
    assert isinstance(answer, Response)
    return answer


def driving_straight(linear: float = 0.3) -> tuple[Emulator, Profile]:
    """The demo profile's emulated board in Run, driving straight at linear m/s for 1 s."""
    emulator = Emulator(EmulatorConfig(watchdog_ms=600_000))
    profile = load_profile()
    for message in (profile.robot, profile.pid, profile.led, ModeChangeRun(),
                    RunSetVelocity(linear, 0.0)):
        exchange(emulator, encode(message))
    emulator.advance(1.0)
    return emulator, profile


def distance_error(rate: float, *, corrected: bool, seconds: float = 10.0) -> float:
    """Relative error of the reckoner's distance over a straight drive at 0.3 m/s, polled at
    about rate Hz (±1 ms jitter), each answer stamped when its last byte is out."""
    emulator, profile = driving_straight()
    reckoner = DeadReckoner(Geometry.of(profile.robot), repeated_counts=corrected)
    rng = random.Random(int(rate))
    due, start = emulator.now, None
    for _ in range(round(seconds * rate)):
        due += 1.0 / rate
        emulator.advance(max(0.0, due + rng.uniform(-1e-3, 1e-3) - emulator.now))
        read = emulator.ground_truth.x  # the board reads its counters now
        reckoner.feed(exchange(emulator, encode(RunGetStatus())), emulator.now)
        start = read if start is None else start
    assert start is not None
    truth = read - start
    assert truth > 0.25 * seconds
    return (reckoner.x - truth) / truth


@pytest.mark.parametrize("rate", [20.0, 50.0, 100.0])
def test_the_correction_holds_at_every_poll_rate_while_the_board_stalls(rate: float) -> None:
    """The partial count is still measured from the last tick of the timer's own grid (the
    loop stalls only while answering, and the host sends nothing then), so the board still
    over-counts by poll ÷ (2 × 1464.84); the reckoner, timing its correction by the stamps
    and not by the stalled HAL clock, removes it."""
    raw = distance_error(rate, corrected=False)
    assert raw == pytest.approx(rate / (2 * CONTROL_HZ), rel=0.15)
    assert abs(distance_error(rate, corrected=True)) < 0.0015
