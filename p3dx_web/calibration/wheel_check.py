"""The wheel check, sans I/O: each wheel's ticks over a measured drive against its setting.

The robot is told to drive straight; where it really ended (x, y in its start frame, REP-103)
gives the arc it drove, taken as one constant curvature from heading 0: turn θ = 2·atan2(y, x),
length s = chord·(θ/2)/sin(θ/2), and each wheel rolled s ∓ θ·b/2. A wheel's ticks over its
real distance times its circumference are its real ticks per revolution. On the stock board
the left encoder counts ×2 and the right ×4 (firmware.md item 14): a setting off by 2:1 makes
the board (and the host) see that wheel at half or twice its speed, and the "straight" drive
a tight arc. UMBmark's small-error formulas cannot fix that; this check snaps it to the
factor of two and leaves the fine wheel size to UMBmark.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from p3dx_web.odometry.reckoner import Geometry

MODE_FACTORS = (0.5, 2.0)
"""The encoder-mode mismatches of the real board: ×2 counted where ×4 was set, and back."""
MATCH = (0.8, 1.25)
"""A measured/configured ratio in here is the right mode (UMBmark fixes the rest)."""
SNAP = 0.2
"""A ratio within 20 % of 0.5 or 2 is a mode mismatch."""


@dataclass(frozen=True)
class WheelVerdict:
    """One wheel: its ticks, real distance, ticks per revolution measured, set and to set."""

    wheel: str
    ticks: float
    distance: float
    measured: float
    configured: int
    ratio: float
    suggested: int
    mode_mismatch: bool


@dataclass(frozen=True)
class WheelCheck:
    """Both wheels' verdicts, the arc driven, and what to say to the operator."""

    left: WheelVerdict
    right: WheelVerdict
    turn: float
    length: float

    @property
    def mismatch(self) -> bool:
        """A wheel's ticks per revolution is off by the encoder-mode factor of two."""
        return self.left.mode_mismatch or self.right.mode_mismatch

    def advice(self) -> str:
        """One sentence: what to set, or that the setting is right."""
        wrong = [w for w in (self.left, self.right) if w.mode_mismatch]
        if not wrong:
            return ("both wheels count as configured (within 25 %): "
                    "the squares fix the wheel sizes and the baseline")
        return "; ".join(
            f"the {w.wheel} encoder counts {w.ratio:.2f} × its setting: set "
            f"ticks_per_revolution_{w.wheel} = {w.suggested} (was {w.configured}; the stock "
            "board counts the left encoder ×2 and the right ×4)" for w in wrong)


def arc_of(x: float, y: float) -> tuple[float, float]:
    """(turn θ, length s) of the constant-curvature arc from the origin, heading 0, to (x, y)."""
    chord = math.hypot(x, y)
    turn = 2.0 * math.atan2(y, x)
    half = 0.5 * turn
    length = chord if abs(half) < 1e-9 else chord * half / math.sin(half)
    return turn, length


def check(ticks: tuple[float, float], end: tuple[float, float], geometry: Geometry,
          commanded: float) -> WheelCheck:
    """The verdict for ticks (left, right) counted while driving `commanded` m straight by
    the odometry, the robot really ending at end (start frame). ValueError for silly input."""
    x, y = end
    if not all(math.isfinite(v) for v in (*ticks, x, y, commanded)) or commanded <= 0:
        raise ValueError("ticks, the end point and the distance must be finite numbers")
    chord = math.hypot(x, y)
    if not 0.1 * commanded <= chord <= 3.0 * commanded:
        raise ValueError(f"the robot was told to drive {commanded:g} m and is measured "
                         f"{chord:.3f} m from its start: check the measurement")
    if x <= 0 and abs(y) < 0.1 * commanded:
        raise ValueError("the robot is measured behind its start: x is forward, y is left")
    turn, length = arc_of(x, y)
    half_turn = 0.5 * turn * geometry.baseline
    verdicts = []
    for wheel, count, rolled, circumference, configured in (
            ("left", ticks[0], length - half_turn, geometry.circumference_left,
             geometry.ticks_per_revolution_left),
            ("right", ticks[1], length + half_turn, geometry.circumference_right,
             geometry.ticks_per_revolution_right)):
        if rolled <= 0.05 * commanded or count <= 0:
            raise ValueError(f"the {wheel} wheel did not roll forward over this drive: "
                             "check the measurement, or that the encoder is connected")
        measured = count / rolled * circumference
        ratio = measured / configured
        factor = next((f for f in MODE_FACTORS if abs(ratio / f - 1.0) <= SNAP), None)
        if factor is None and not MATCH[0] <= ratio <= MATCH[1]:
            raise ValueError(f"the {wheel} wheel counts {ratio:.2f} × its setting: neither "
                             "right nor the ×2/×4 mode mismatch; check the measurement and "
                             "the wheel's ticks per revolution")
        suggested = round(configured * factor) if factor else configured
        verdicts.append(WheelVerdict(wheel, count, rolled, measured, configured, ratio,
                                     suggested, factor is not None))
    return WheelCheck(verdicts[0], verdicts[1], turn, length)
