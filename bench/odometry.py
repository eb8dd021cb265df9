"""Odometry against ground truth: the board's own pose and the host's reckoner, on fixed courses.

Virtual time on the pure emulator (`emulator.board.Emulator`), driven through the protocol as
the server drives it: the demo profile, ModeChange_Run, then a Run_SetVelocity every 20 ms
(± 2 ms, seeded) whose answer feeds `DeadReckoner`. Courses: a 2 m square clockwise and
counter-clockwise, a figure eight, slow arcs at 0.2 rad/s and ten minutes of seeded random
teleop; once with the demo's true geometry, once with a robot whose true baseline is 5 %
larger and right wheel 1 % larger than the firmware is told. Cost: `feed` per answer against
a bare `protocol.decode` of the same answers, in the same run.
"""

from __future__ import annotations

import math
import random
from collections.abc import Iterator
from dataclasses import dataclass

from emulator import DEMO_PROFILE_PATH, Emulator, EmulatorConfig, load_profile
from p3dx_web.odometry.host import repeats_counts
from p3dx_web.odometry.reckoner import DeadReckoner, Geometry, wrap_angle
from protocol import ModeChangeRun, Response, RunSetVelocity, decode, encode

from .common import Row, per_call

POLL = 0.02
POLL_JITTER = 0.002
FRAME_TIME = 41 * 10 / 115200
"""s: one frame on the wire; the answer arrives this long after the board read the request."""
Segment = tuple[float, float, float]
"""(linear m/s, angular rad/s, seconds)."""


def square(clockwise: bool) -> list[Segment]:
    """2 m sides at 0.3 m/s, 90° turns in place at 0.5 rad/s."""
    turn = -0.5 if clockwise else 0.5
    return [(0.3, 0.0, 2.0 / 0.3), (0.0, turn, math.pi / 2 / 0.5)] * 4 + [(0.0, 0.0, 1.0)]


def figure_eight() -> list[Segment]:
    """Two 1 m circles at 0.3 m/s, one each way."""
    lap = 2 * math.pi / 0.3
    return [(0.3, 0.3, lap), (0.3, -0.3, lap), (0.0, 0.0, 1.0)]


def slow_arcs() -> list[Segment]:
    """Four 10 s arcs at 0.2 rad/s, alternating sides, at 0.3 m/s."""
    return [(0.3, 0.2, 10.0), (0.3, -0.2, 10.0)] * 2 + [(0.0, 0.0, 1.0)]


def random_teleop(seconds: float, seed: int = 12) -> list[Segment]:
    """Seeded random driving: a new command every 0.5-3 s, one in ten a stop."""
    rng = random.Random(seed)
    out: list[Segment] = []
    total = 0.0
    while total < seconds:
        hold = rng.uniform(0.5, 3.0)
        if rng.random() < 0.1:
            out.append((0.0, 0.0, hold))
        else:
            out.append((rng.uniform(-0.3, 0.6), rng.uniform(-1.2, 1.2), hold))
        total += hold
    return out


@dataclass
class Track:
    """Errors of one estimate against the truth, sampled at every answer."""

    squared: float = 0.0
    samples: int = 0
    final_position: float = 0.0
    final_heading: float = 0.0

    def add(self, estimate: tuple[float, float, float], truth: tuple[float, float, float]) -> None:
        """Record one sample."""
        error = math.hypot(estimate[0] - truth[0], estimate[1] - truth[1])
        self.squared += error * error
        self.samples += 1
        self.final_position = error
        self.final_heading = abs(wrap_angle(estimate[2] - truth[2]))

    @property
    def rms(self) -> float:
        """RMS position error over the course."""
        return math.sqrt(self.squared / max(1, self.samples))


def _answers(board: Emulator, course: list[Segment], seed: int
             ) -> Iterator[tuple[Response, float]]:
    """Drive the course as the server would; yield each status answer and its arrival time."""
    rng = random.Random(seed)
    for linear, angular, seconds in course:
        end = board.now + seconds
        while board.now < end:
            board.advance(POLL + rng.uniform(-POLL_JITTER, POLL_JITTER))
            answer = decode(board.feed(encode(RunSetVelocity(linear, angular)))[:41])
            assert isinstance(answer, Response) and answer.result == 0, answer
            yield answer, board.now + FRAME_TIME


def run_course(course: list[Segment], config: EmulatorConfig, seed: int = 1
               ) -> tuple[Track, Track, list[tuple[Response, float]]]:
    """One course on a fresh board: (board's errors, host's errors, the answers)."""
    profile = load_profile(DEMO_PROFILE_PATH)
    board = Emulator(config)
    for request in (profile.robot, profile.pid, profile.led, ModeChangeRun()):
        answer = decode(board.feed(encode(request))[:41])
        assert isinstance(answer, Response) and answer.result == 0, (request, answer)
        board.advance(0.01)  # the board takes nothing in while it answers
    reckoner = DeadReckoner(Geometry.of(profile.robot), control_hz=config.control_hz,
                            repeated_counts=repeats_counts(config))
    board_track, host_track = Track(), Track()
    answers = []
    for answer, stamp in _answers(board, course, seed):
        reckoner.feed(answer, stamp)
        answers.append((answer, stamp))
        truth = board.ground_truth
        true_pose = (truth.x, truth.y, truth.theta)
        board_theta = math.atan2(-answer.orientation_y, answer.orientation_x)
        board_track.add((answer.position_x, answer.position_y, board_theta), true_pose)
        host_track.add((reckoner.x, reckoner.y, reckoner.theta), true_pose)
    return board_track, host_track, answers


def courses(quick: bool) -> dict[str, list[Segment]]:
    """The fixed course (shortened in quick mode)."""
    if quick:
        return {"slow arcs": [(0.3, 0.2, 2.0)], "random teleop": random_teleop(3.0)}
    return {"square CW": square(True), "square CCW": square(False),
            "figure eight": figure_eight(), "slow arcs": slow_arcs(),
            "random teleop 10 min": random_teleop(600.0)}


def geometries() -> dict[str, EmulatorConfig]:
    """The demo's true geometry, and a robot that differs from what the firmware is told."""
    base = EmulatorConfig()
    wider = EmulatorConfig.from_mapping({
        "true_baseline": base.true_baseline * 1.05,
        "true_wheel_circumference_right": base.true_wheel_circumference_right * 1.01,
    }, base)
    return {"matching geometry": base, "baseline +5 %, right wheel +1 %": wider}


def cost_rows(answers: list[tuple[Response, float]], quick: bool) -> list[Row]:
    """feed() per answer, plain and across a loss, against a bare decode of the same frames."""
    frames = [encode(answer) for answer, _ in answers]
    reckoner = DeadReckoner()
    number = len(answers)

    def feed_all() -> None:
        for answer, stamp in answers:
            reckoner.feed(answer, stamp)

    def feed_lost() -> None:
        for answer, stamp in answers:
            reckoner.feed(answer, stamp, lost=1)

    def decode_all() -> None:
        for frame in frames:
            decode(frame)

    repeat = 2 if quick else 7
    feed = per_call(feed_all, number=1, repeat=repeat) / number
    lost = per_call(feed_lost, number=1, repeat=repeat) / number
    bare = per_call(decode_all, number=1, repeat=repeat) / number
    return [
        Row("protocol.decode per status frame", bare * 1e6, "µs", "baseline"),
        Row("reckoner feed per answer", feed * 1e6, "µs", "target ≤ 5"),
        Row("reckoner feed per answer after a loss (bridged)", lost * 1e6, "µs"),
        Row("reckoner feed / decode", feed / bare, "ratio", "the reckoner next to decoding"),
    ]


def run(quick: bool = False) -> list[Row]:
    """The table of the issue's bench; quick=True takes a few seconds."""
    rows: list[Row] = []
    recorded: list[tuple[Response, float]] = []
    for geometry, config in geometries().items():
        for name, course in courses(quick).items():
            board, host, answers = run_course(course, config)
            recorded = recorded or answers
            label = f"{geometry}, {name}"
            for who, track in (("board", board), ("host", host)):
                rows += [
                    Row(f"{label}: {who} final position error", track.final_position, "m"),
                    Row(f"{label}: {who} RMS position error", track.rms, "m"),
                    Row(f"{label}: {who} final heading error", math.degrees(track.final_heading),
                        "°"),
                ]
            if geometry == "matching geometry" and name == "slow arcs":
                ratio = board.final_position / max(host.final_position, 1e-9)
                rows.append(Row(f"{label}: board / host final position error", ratio, "ratio",
                                "target ≥ 10"))
    return rows + cost_rows(recorded, quick)
