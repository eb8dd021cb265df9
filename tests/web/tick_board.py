"""A minimal board for the reckoner's unit tests: true wheels, encoders, control ticks, status.

Written from firmware.md alone (no emulator code): encoders floor the true wheel rotation; a
control tick every 1/control_hz s adds each encoder's count to the status accumulator and
moves the board's pose by the firmware's rule (straight below 0.005 rad per tick); a status
answer reports the accumulator plus the count since the last control tick, read without
clearing it (the repeated partial count). The true pose follows exact arcs.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field

from protocol import Response

TICK = 0.195 * math.pi / 19150


@dataclass
class TickBoard:
    """Drive with `run(v_left, v_right, seconds)`; it returns (answer, arrival stamp) pairs."""

    baseline: float = 0.33
    metres_per_tick: tuple[float, float] = (TICK, TICK)
    control_hz: float = 96e6 / 65536
    poll_period: float = 0.02
    jitter: float = 0.002
    """s: uniform jitter of each poll time."""
    delivery: float = 0.004
    """s: from the board's read to the host's arrival stamp."""
    seed: int = 1
    t: float = 0.0
    truth: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    board: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    position: list[float] = field(default_factory=lambda: [0.0, 0.0])
    """True wheel rotation in ticks (float)."""
    read_truth: tuple[float, ...] = (0.0, 0.0, 0.0)
    """The true pose when the last status was read."""
    read_ticks: tuple[int, int] = (0, 0)
    """The encoder counts since power-up when the last status was read."""

    def __post_init__(self) -> None:
        self._rng = random.Random(self.seed)
        self._counted = [0, 0]
        self._acc = [0, 0]
        self._control_index = 1
        self._next_poll = self._poll_after(0.0)
        self._last_ms = 0

    def _poll_after(self, t: float) -> float:
        return t + self.poll_period + self._rng.uniform(-self.jitter, self.jitter)

    def run(self, v_left: float, v_right: float, seconds: float) -> list[tuple[Response, float]]:
        """Hold wheel speeds (m/s) for seconds; every status answer the host would get."""
        out = []
        end = self.t + seconds
        while True:
            control = self._control_index / self.control_hz
            due = min(control, self._next_poll)
            if due > end:
                self._move(v_left, v_right, end - self.t)
                return out
            self._move(v_left, v_right, due - self.t)
            if due == control:
                self._control_index += 1
                self._control_tick()
            else:
                self._next_poll = self._poll_after(due)
                out.append((self._status(), due + self.delivery))

    def _move(self, v_left: float, v_right: float, dt: float) -> None:
        if dt <= 0:
            return
        self.t += dt
        d_left, d_right = v_left * dt, v_right * dt
        self.position[0] += d_left / self.metres_per_tick[0]
        self.position[1] += d_right / self.metres_per_tick[1]
        x, y, theta = self.truth
        turn = (d_right - d_left) / self.baseline
        d = (d_left + d_right) / 2
        chord = d if turn == 0 else d * math.sin(turn / 2) / (turn / 2)
        self.truth = [x + chord * math.cos(theta + turn / 2),
                      y + chord * math.sin(theta + turn / 2), theta + turn]

    def _counts(self) -> list[int]:
        return [math.floor(p) - c for p, c in zip(self.position, self._counted, strict=True)]

    def _control_tick(self) -> None:
        counts = self._counts()
        self._counted = [c + n for c, n in zip(self._counted, counts, strict=True)]
        self._acc = [a + n for a, n in zip(self._acc, counts, strict=True)]
        d_left, d_right = counts[0] * self.metres_per_tick[0], counts[1] * self.metres_per_tick[1]
        x, y, theta = self.board
        turn = (d_right - d_left) / self.baseline
        if abs(turn) < 0.005:
            d = (d_left + d_right) / 2
            self.board = [x + d * math.cos(theta), y + d * math.sin(theta), theta]
        else:
            r = d_right / turn - self.baseline / 2
            self.board = [x + r * (math.sin(theta + turn) - math.sin(theta)),
                          y - r * (math.cos(theta + turn) - math.cos(theta)), theta + turn]

    def _status(self) -> Response:
        self.read_truth = tuple(self.truth)
        self.read_ticks = (math.floor(self.position[0]), math.floor(self.position[1]))
        partial = self._counts()
        ticks = [a + p for a, p in zip(self._acc, partial, strict=True)]
        self._acc = [0, 0]
        now_ms = math.floor(self.t * 1000)
        delta, self._last_ms = (now_ms - self._last_ms) & 0xFFFF, now_ms
        x, y, theta = self.board
        return Response(ticks_left=ticks[0], ticks_right=ticks[1], position_x=x, position_y=y,
                        orientation_x=math.cos(theta), orientation_y=-math.sin(theta),
                        delta_millis=delta)
