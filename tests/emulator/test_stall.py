"""The control-loop stall (firmware.md item 16), in virtual time.

Every interrupt has priority 0 and the answer is sent, blocking, from inside the receive-
complete interrupt: while it goes out nothing else runs. TIM6 updates merge into one tick at
its end, SysTick's too (the HAL clock loses them), button edges and the watchdog wait.
"""

from __future__ import annotations

import itertools
import random

import pytest

from emulator import Emulator, EmulatorConfig, Mode
from emulator.config import CONTROL_HZ
from emulator.hardware import ANSWER_LATENCY_NS
from protocol import FRAME_SIZE, EmergencyBegin, RunGetStatus, RunSetVelocity, encode

from .conftest import drive_config, send

BLOCK_S = FRAME_SIZE * 10 / 115200 + ANSWER_LATENCY_NS / 1e9
"""One answer: the handler, then 41 bytes at 115200 baud, 3.569 ms."""


class TickCounter:
    """Counts the control ticks the firmware runs (the handler is the firmware's own)."""

    def __init__(self, emulator: Emulator) -> None:
        self.times: list[float] = []
        self._emulator = emulator
        self._tick = emulator.firmware.control_tick
        emulator.firmware.control_tick = self  # type: ignore[method-assign]

    def __call__(self, now_ms: int) -> None:
        self.times.append(self._emulator.now)
        self._tick(now_ms)


def driving(speed: float = 0.3, config: EmulatorConfig | None = None) -> Emulator:
    """A board configured with the demo profile, driving straight, the watchdog out of reach."""
    emulator = drive_config(Emulator(config or EmulatorConfig(watchdog_ms=600_000)))
    send(emulator, RunSetVelocity(speed, 0.0))
    emulator.advance(1.0)
    return emulator


def poll(emulator: Emulator, rate: float, seconds: float, seed: int = 1) -> int:
    """Status requests at about rate per second (±1 ms: a host is not locked to the board's
    millisecond), each sent once the previous answer is out; returns how many."""
    rng = random.Random(seed)
    due, end, count = emulator.now, emulator.now + seconds, 0
    while True:
        due += 1.0 / rate
        if due > end:
            emulator.advance(max(0.0, end - emulator.now))
            return count
        emulator.advance(max(0.0, due + rng.uniform(-1e-3, 1e-3) - emulator.now))
        send(emulator, RunGetStatus())
        count += 1


def test_timer_updates_during_an_answer_merge_into_one_tick_at_its_end() -> None:
    emulator = driving()
    ticks = TickCounter(emulator)
    emulator.advance(0.01)
    emulator.feed(encode(RunGetStatus()))
    began, free = emulator.now, emulator.line_free_at
    assert emulator.cpu_busy
    emulator.advance(free - began)
    assert not emulator.cpu_busy
    during = [t for t in ticks.times if began < t]
    assert during == [pytest.approx(free, abs=1e-9)]  # 5 or 6 updates, one tick, at the end
    emulator.advance(0.01)
    after = [t for t in ticks.times if t > free]
    gaps = [b - a for a, b in itertools.pairwise(after)]
    assert gaps and all(g == pytest.approx(1 / CONTROL_HZ, abs=1e-8) for g in gaps)


def test_at_80_exchanges_a_second_the_loop_runs_about_1127_times() -> None:
    """The timer's updates that fall inside an answer make one tick: f − n·(f·L − 1) a
    second at n answers of L s each (the issue guessed ~1050, leaving out the merged tick)."""
    emulator = driving()
    ticks = TickCounter(emulator)
    start = emulator.now
    answers = poll(emulator, 80.0, 5.0)
    rate = len(ticks.times) / (emulator.now - start)
    n = answers / (emulator.now - start)
    assert n == pytest.approx(80.0, rel=0.01)
    assert rate == pytest.approx(CONTROL_HZ - n * (CONTROL_HZ * BLOCK_S - 1), rel=0.005)
    assert rate == pytest.approx(1127, abs=10)


def test_an_unpaced_board_never_stalls() -> None:
    emulator = driving(config=EmulatorConfig(watchdog_ms=600_000, baud=None))
    ticks = TickCounter(emulator)
    start, hal = emulator.now, emulator.hal_ms
    poll(emulator, 80.0, 2.0)
    assert len(ticks.times) / (emulator.now - start) == pytest.approx(CONTROL_HZ, rel=0.001)
    assert emulator.hal_ms - hal == pytest.approx((emulator.now - start) * 1000, abs=1)


def test_the_hal_clock_loses_every_millisecond_of_an_answer_but_one() -> None:
    """SysTick cannot preempt the answer either: its 3 or 4 interrupts run as one, so each
    answer costs HAL_GetTick() 2.57 ms on average, and delta_millis counts short."""
    emulator = driving()
    start, hal = emulator.now, emulator.hal_ms
    first = send(emulator, RunGetStatus())
    assert first.delta_millis > 0
    answers = 1 + poll(emulator, 50.0, 10.0)
    real_ms = (emulator.now - start) * 1000
    lost = (real_ms - (emulator.hal_ms - hal)) / answers
    assert lost == pytest.approx(BLOCK_S * 1000 - 1, abs=0.1)


def test_delta_millis_counts_the_hal_clock_not_the_wall() -> None:
    emulator = driving()
    send(emulator, RunGetStatus())
    statuses = []
    for _ in range(50):
        emulator.advance(0.0203)  # 20.3 ms after the previous answer is out
        hal = emulator.hal_ms
        statuses.append((send(emulator, RunGetStatus()).delta_millis, hal))
    steps = [b - a for (_, a), (_, b) in itertools.pairwise(statuses)]
    assert [d for d, _ in statuses[1:]] == steps
    assert sum(steps) / len(steps) == pytest.approx(20.3 + BLOCK_S * 1000 - 2.57, abs=0.2)


def test_the_merged_tick_reads_the_wheels_too_fast_and_the_pid_brakes() -> None:
    """Its distance covers the answer and more, its elapsed HAL ms only one or two: the
    speed it measures is several times the true one, and for one tick the PID brakes."""
    emulator = driving()
    emulator.advance(0.0101)
    emulator.feed(encode(RunGetStatus()))
    emulator.advance(emulator.line_free_at - emulator.now)
    true_speed = emulator.wheel_speeds[0]
    assert true_speed == pytest.approx(0.3, rel=0.1)
    assert emulator.firmware.state.speeds[0] > 2 * true_speed
    assert emulator.duty[0] < 0 and emulator.duty[1] < 0
    emulator.advance(2 / CONTROL_HZ)
    assert emulator.duty[0] > 0 and emulator.duty[1] > 0


def test_a_busy_host_slows_the_robot() -> None:
    """The braking ticks add up: the more answers, the further below the command (the same
    board unpaced, whose answers take no time, holds it at every poll rate)."""
    speeds = {}
    for baud in (115200, None):
        for rate in (10.0, 50.0, 100.0):
            emulator = driving(config=EmulatorConfig(watchdog_ms=600_000, baud=baud))
            x, start = emulator.ground_truth.x, emulator.now
            poll(emulator, rate, 3.0)
            speeds[baud, rate] = (emulator.ground_truth.x - x) / (emulator.now - start)
            assert emulator.mode is Mode.RUN
    unpaced = [speeds[None, rate] for rate in (10.0, 50.0, 100.0)]
    assert max(unpaced) - min(unpaced) < 0.001
    slowdown = [1 - speeds[115200, rate] / speeds[None, rate] for rate in (10.0, 50.0, 100.0)]
    assert 0 < slowdown[0] < slowdown[1] < slowdown[2] < 0.1
    assert slowdown[1] > 0.02


def test_the_boards_heading_turns_at_the_merged_ticks_only() -> None:
    """At 3 rad/s one regular tick turns 0.002 rad (straight for the firmware); the merged
    tick after an answer covers 4 ms or more, 0.013 rad: a turn. Silent, the heading stays."""
    emulator = drive_config(Emulator(EmulatorConfig(watchdog_ms=600_000)))
    send(emulator, RunSetVelocity(0.0, 3.0))
    emulator.advance(1.0)
    assert emulator.odometry.theta == 0.0
    answers = poll(emulator, 20.0, 1.0)
    turned = emulator.odometry.theta
    assert 0 < turned < 3.0 * 1.0 / 2
    assert turned == pytest.approx(answers * 3.0 * (BLOCK_S + 0.5 / CONTROL_HZ), rel=0.35)


def test_a_button_edge_during_an_answer_waits_for_its_end() -> None:
    """EXTI15_10 has priority 0 too: the release is taken when the CPU leaves the answer."""
    emulator = driving()
    emulator.set_user_button(True)
    emulator.advance(0.3)
    emulator.feed(encode(RunGetStatus()))
    emulator.set_user_button(False)
    assert emulator.mode is Mode.RUN  # the edge is pending
    emulator.advance(emulator.line_free_at - emulator.now - 1e-6)
    assert emulator.mode is Mode.RUN
    emulator.advance(1e-6)
    assert emulator.mode is Mode.EMERGENCY


def test_a_long_press_is_counted_on_the_hal_clock() -> None:
    """2 s of HAL ms: with a host polling at 100 Hz that is about 2.9 s of real time."""
    emulator = driving()
    send(emulator, EmergencyBegin())
    assert emulator.mode is Mode.EMERGENCY
    emulator.advance(0.3)
    emulator.set_user_button(True)
    start = emulator.now
    poll(emulator, 100.0, 2.1)  # answered NotAvailable, each still an answer
    emulator.set_user_button(False)
    assert emulator.mode is Mode.EMERGENCY  # 2.1 s held, under 2000 HAL ms: a short press
    emulator.advance(0.3)
    emulator.set_user_button(True)
    poll(emulator, 100.0, 3.0)
    emulator.set_user_button(False)
    assert emulator.mode is Mode.RUN and emulator.now - start > 5.0
