"""UMBmark's estimator, sans I/O: endpoint error clusters → wheel-diameter ratio and baseline.

Borenstein & Feng, "Measurement and correction of systematic odometry errors in mobile
robots", IEEE Trans. Robotics and Automation 12(6), 1996. The robot drives a square of side L
clockwise and counter-clockwise, each run closing on its odometry; the error of a run is where
the robot really is minus where its odometry says it is, both in the start frame (REP-103: x
forward at the start, y left). With the centres of gravity of the CW and CCW errors:

    α = (x_cw + x_ccw) / (−4L) = (y_cw − y_ccw) / (−4L)     turn deficit per corner (rad)
    β = (x_cw − x_ccw) / (−4L) = (y_cw + y_ccw) / (−4L)     heading gained per side (rad, CCW)

(each pair is averaged). α > 0: the robot turns less than its odometry says, its baseline is
larger than configured. β > 0: it curves left while its odometry says straight, the right
wheel is larger. Then R = (L/2)/sin(β/2), E_d = D_R/D_L = (R + b/2)/(R − b/2), E_b =
(π/2)/(π/2 − α), and the corrected geometry keeps the average wheel size: D_L' = 2/(E_d + 1)·D_L,
D_R' = 2/(1/E_d + 1)·D_R, b' = E_b·b. The signs were derived for this frame by simulating the
square (tests/calibration), not copied from the paper's figure.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

Point = tuple[float, float]


@dataclass(frozen=True)
class Geometry:
    """The geometry the reckoner (and board) use: baseline and each wheel's circumference (m)."""

    baseline: float
    circumference_left: float
    circumference_right: float


@dataclass(frozen=True)
class UmbmarkResult:
    """Everything the paper reports, and the corrected geometry."""

    side: float
    cw_center: Point
    ccw_center: Point
    e_max_syst: float
    """m: the larger distance of the two centres of gravity from zero (the figure of merit)."""
    alpha: float
    beta: float
    radius: float
    """m: the curve radius of a side (inf when β = 0)."""
    e_d: float
    e_b: float
    before: Geometry
    corrected: Geometry


def center(points: Sequence[Point]) -> Point:
    """The centre of gravity of a cluster of errors."""
    if not points:
        raise ValueError("a cluster needs at least one run")
    return (sum(p[0] for p in points) / len(points), sum(p[1] for p in points) / len(points))


def e_max_syst(cw: Sequence[Point], ccw: Sequence[Point]) -> float:
    """max(|c.g. CW|, |c.g. CCW|): the paper's measure of systematic odometry error."""
    return max(math.hypot(*center(cw)), math.hypot(*center(ccw)))


def estimate(side: float, cw: Sequence[Point], ccw: Sequence[Point],
             geometry: Geometry) -> UmbmarkResult:
    """UMBmark from the CW and CCW error clusters of squares of this side, driven with geometry."""
    if not (side > 0 and math.isfinite(side)):
        raise ValueError("the square's side must be a positive length")
    points = [*cw, *ccw]
    if not all(math.isfinite(v) for p in points for v in p):
        raise ValueError("every error must be a finite number")
    (x_cw, y_cw), (x_ccw, y_ccw) = center(cw), center(ccw)
    alpha = ((x_cw + x_ccw) + (y_cw - y_ccw)) / (-8.0 * side)
    beta = ((x_cw - x_ccw) + (y_cw + y_ccw)) / (-8.0 * side)
    if not abs(alpha) < math.pi / 4 or not abs(beta) < math.pi / 4:
        raise ValueError("errors this large are not systematic odometry errors "
                         "(check the measurements)")
    b = geometry.baseline
    if beta == 0.0:
        radius, e_d = math.inf, 1.0
    else:
        radius = (side / 2.0) / math.sin(beta / 2.0)
        e_d = (radius + b / 2.0) / (radius - b / 2.0)
    e_b = (math.pi / 2.0) / (math.pi / 2.0 - alpha)
    corrected = Geometry(
        baseline=e_b * b,
        circumference_left=2.0 / (e_d + 1.0) * geometry.circumference_left,
        circumference_right=2.0 / (1.0 / e_d + 1.0) * geometry.circumference_right,
    )
    return UmbmarkResult(side, (x_cw, y_cw), (x_ccw, y_ccw), e_max_syst(cw, ccw), alpha, beta,
                         radius, e_d, e_b, geometry, corrected)


def run_error(actual: Point, odometry: Point) -> Point:
    """One run's error: where the robot really is minus where its odometry says (start frame)."""
    return (actual[0] - odometry[0], actual[1] - odometry[1])
