"""The host twist against the stalling board, in virtual time.

The faithful emulator (115200 baud: every answer stops the board's HAL clock for about
2.57 ms, so `delta_millis` comes up short) polled at 20, 50 and 100 Hz while driving
straight at 0.3 m/s; the reckoner's velocity is judged against the physics' true velocity
over the same intervals (each from one counter read to the next).
"""

from __future__ import annotations

import random
import statistics
from dataclasses import dataclass

import pytest

from p3dx_web.odometry.reckoner import DeadReckoner, Geometry
from protocol import RunGetStatus, encode
from tests.web.test_reckoner_stall import driving_straight, exchange

HAL_LOSS_S = 2.57e-3
"""What the board's HAL clock loses per answer (docs/firmware.md, item 16)."""


@dataclass
class Drive:
    """Per-answer figures of one polled drive (the first second's settling left out)."""

    truth: list[float]
    """m/s: the physics' velocity from the board's previous counter read to this one (a
    lost answer's read too: its counts restarted)."""
    twist: list[float]
    """m/s: the reckoner's linear velocity after this answer."""
    old: list[float]
    """m/s: this answer's (corrected) ticks over `delta_millis` (the old time base)."""
    after_gap: list[int]
    """Indices of the answers that came right after a lost one."""
    distance: tuple[float, float]
    """m: (reckoner, truth) over the whole drive."""


def drive(rate: float, *, lose_every: int = 0, seconds: float = 10.0,
          host_delay: float = 0.0) -> Drive:
    """Poll the driving emulator at about rate Hz (±1 ms jitter); with lose_every, every
    lose_every-th answer is exchanged (the board stalls for it) but never reaches the host;
    host_delay: up to that many seconds (uniform) between an answer and its stamp, as a busy
    host's scheduler adds."""
    emulator, profile = driving_straight()
    geometry = Geometry.of(profile.robot)
    reckoner = DeadReckoner(geometry)
    per_tick = (geometry.circumference_left / geometry.ticks_per_revolution_left,
                geometry.circumference_right / geometry.ticks_per_revolution_right)
    rng = random.Random(int(rate) + lose_every)
    result = Drive([], [], [], [], (0.0, 0.0))
    due, lost, previous, start = emulator.now, 0, None, None
    for count in range(1, round(seconds * rate) + 1):
        due += 1.0 / rate
        emulator.advance(max(0.0, due + rng.uniform(-1e-3, 1e-3) - emulator.now))
        read = (emulator.now, emulator.ground_truth.x)  # the board reads its counters now
        answer = exchange(emulator, encode(RunGetStatus()))
        if lose_every and count % lose_every == 0:  # its counts restarted all the same
            lost, previous = lost + 1, read
            continue
        before = reckoner.wheel_ticks
        reckoner.feed(answer, emulator.now + rng.uniform(0.0, host_delay), lost=lost)
        if previous is not None and count > rate:
            if lost:
                result.after_gap.append(len(result.truth))
            result.truth.append((read[1] - previous[1]) / (read[0] - previous[0]))
            result.twist.append(reckoner.linear)
            ticks = [now - then for now, then in zip(reckoner.wheel_ticks, before, strict=True)]
            covered = 0.5 * (ticks[0] * per_tick[0] + ticks[1] * per_tick[1])
            result.old.append(covered / (answer.delta_millis / 1000.0))
        if start is None:
            start = (reckoner.x, read[1])
        lost, previous = 0, read
    assert start is not None and previous is not None
    result.distance = (reckoner.x - start[0], previous[1] - start[1])
    assert result.distance[1] > 0.25 * seconds
    return result


def mean_error(estimate: list[float], truth: list[float]) -> float:
    """Relative error of the estimate's mean against the truth's mean."""
    return statistics.fmean(estimate) / statistics.fmean(truth) - 1.0


@pytest.mark.parametrize("rate", [20.0, 50.0, 100.0])
def test_the_twist_is_true_while_the_board_stalls(rate: float) -> None:
    """Ticks over `delta_millis` read high by the milliseconds each answer's stall takes
    (about 5, 15 and 35 % at 20, 50 and 100 Hz); the twist, timed by `delta_millis` plus the
    running mean of what the stamps say it misses, matches the physics in the mean (to 0.5 %:
    the board's whole milliseconds leave up to +0.3 % at 100 Hz). Left in it: the
    repeated-count correction's phase noise and the ticks' quantisation."""
    run = drive(rate)
    lost_ms = rate * HAL_LOSS_S
    old = mean_error(run.old, run.truth)
    assert old == pytest.approx(lost_ms / (1.0 - lost_ms), rel=0.1)
    assert abs(mean_error(run.twist, run.truth)) < 0.005
    pairs = zip(run.twist, run.truth, strict=True)
    spread = statistics.fmean((twist - truth) ** 2 for twist, truth in pairs) ** 0.5
    assert spread < 0.05 * statistics.fmean(run.truth)  # each answer's, not only the mean


def test_a_busy_hosts_stamp_jitter_does_not_reach_each_answers_twist() -> None:
    """Up to 5 ms between an answer and its stamp (a loaded 2-core machine): timed by the
    stamps alone each 20 ms interval's twist would swing by a quarter; the running mean of
    the stalls keeps each answer's within 5 % and the mean within 0.5 %."""
    run = drive(50.0, host_delay=5e-3)
    assert abs(mean_error(run.twist, run.truth)) < 0.005
    pairs = zip(run.twist, run.truth, strict=True)
    spread = statistics.fmean((twist - truth) ** 2 for twist, truth in pairs) ** 0.5
    assert spread < 0.05 * statistics.fmean(run.truth)


def test_the_old_time_base_was_fifteen_percent_high_at_fifty_hertz() -> None:
    """The figure the fix is about: at a 50 Hz poll, ticks over `delta_millis` read about
    15 % high."""
    run = drive(50.0)
    assert 0.12 < mean_error(run.old, run.truth) < 0.18


@pytest.mark.parametrize("rate", [50.0, 100.0])
def test_after_a_lost_answer_the_twist_and_the_gap_are_timed_right(rate: float) -> None:
    """After a lost answer the stamps span more than this answer's ticks: its time is
    `delta_millis` plus the stalls' running mean, so its twist is true too, and the gap's
    bridge still holds the distance (to 1 %: with one answer in ten lost it comes up 0.1 to
    0.5 % short, with the old time base as with this one)."""
    run = drive(rate, lose_every=10)
    assert len(run.after_gap) > 5 * rate / 10
    truth = [run.truth[i] for i in run.after_gap]
    twist = [run.twist[i] for i in run.after_gap]
    old = [run.old[i] for i in run.after_gap]
    lost_ms = rate * HAL_LOSS_S
    assert mean_error(old, truth) == pytest.approx(lost_ms / (1.0 - lost_ms), rel=0.25)
    assert abs(mean_error(twist, truth)) < 0.01
    host, true = run.distance
    assert host == pytest.approx(true, rel=0.01)
