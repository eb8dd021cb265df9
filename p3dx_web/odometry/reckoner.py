"""`DeadReckoner`: the robot's pose computed on the host from the status answers' wheel ticks.

Sans I/O, like the framer: fed one status answer at a time (its arrival stamp, and whether
answers were lost before it), it keeps the pose in float64 along the exact arc of each
interval, velocities from the ticks, and a covariance. It shares nothing with the emulator,
whose physics is the ground truth it is judged against.

**Repeated partial counts** (firmware.md, "What the code really does", item 5). Let e(t) be
a wheel's encoder count, T_c = 1 / control_hz the control period and τ_k ∈ [0, T_c) the time
since the last control tick when answer k is read at s_k. Answer k reports

    R_k = e(s_k) − e(s_{k−1}) + p_{k−1},   p_{k−1} = e(s_{k−1}) − e(s_{k−1} − τ_{k−1}),

the partial count answer k−1 already carried. A poll not locked to the control loop sees τ
uniform, so E[p_{k−1}] = r(s_{k−1}) · T_c/2 (r: tick rate) and a plain sum over-counts by
T_c / (2 T) = poll rate ÷ (2 × control rate). The reckoner subtracts p̂ = r̂ · T_c/2, r̂ the
mean of interval k−1's corrected rate and interval k's rate R_k / (T_k + T_c/2) (which
solves R_k = r·T_k + r·T_c/2 at a constant rate): first-order exact under steady
acceleration. T_k is `delta_millis` corrected for the board's stalls (below): its HAL clock
stops while it answers (firmware.md, item 16), its control timer does not. After a gap or a
link-up only interval k's rate is used. What is left is the phase noise, zero-mean,
r·T_c/√12 ticks per answer.

**Time base.** The board's `delta_millis` comes up short while a host talks: its HAL clock
stops for each answer (firmware.md, item 16: about 2.57 ms per answer, 13 % of a 50 Hz
poll's interval), so ticks over `delta_millis` read about 15 % high. The arrival stamps
are unbiased (the counters are read a fixed time before the answer's last byte) but carry
the host's scheduling jitter, several ms on a busy machine. So an interval's time is
`delta_millis` plus the running mean of what it misses over the contiguous intervals
(stamps − `delta_millis`): the stalls' mean without the host's jitter. The velocities, the
twist covariance and the repeated-count correction use it, after a lost answer too.

**Lost answers.** A status exchange whose answer never arrived still restarted the board's
counters, so its ticks are gone. The next answer's ticks cover only its own `delta_millis`;
its distance comes from the board's own pose change across the gap (its translation counts
every control tick), less what this answer's ticks cover; its rotation from the curvature
either side times that distance (the board's heading misses every turn step under 0.005
rad, so it cannot be used). Nearly in place, it is the turn rate either side times the
missing time: the arrival-stamp interval less this answer's corrected `delta_millis`
(arrival jitter goes straight into it). Each gap is counted and inflates the covariance.

**Covariance**: per-wheel distance variance k·|d| (Siegwart's differential-drive model),
propagated through the arc's Jacobians; z, roll and pitch are exact for a planar robot (0).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

from protocol import DEFAULT_ROBOT, ConfigRobot, Response

CONTROL_HZ = 96e6 / 65536
"""The firmware's real control rate: TIM6, prescaler 0, period 65535, 96 MHz (firmware.md)."""
MAX_BRIDGE_SPEED = 2.0
"""m/s: a gap's distance from the board's pose beyond this is not believed (board reset)."""
CURVATURE_MIN_SPEED = 0.05
"""m/s: above this a gap's turn comes from the curvature, below it from the turn rate."""
GAP_HEADING_FLOOR = 1e-8
"""rad²: the least a gap adds to the heading variance."""
FIRST_ANSWER_TWIST_VARIANCE = 1.0
"""Twist variance when the board's own velocity stands in (first answer after link-up)."""
HAL_LAG_SMOOTHING = 0.1
"""Weight of each contiguous interval in the running mean of stamps − `delta_millis`."""


@dataclass(frozen=True)
class Geometry:
    """Wheel geometry as the firmware is told it: baseline, circumferences, ticks per turn."""

    baseline: float
    circumference_left: float
    circumference_right: float
    ticks_per_revolution_left: int
    ticks_per_revolution_right: int

    def __post_init__(self) -> None:
        """Refuse geometry that cannot turn ticks into metres."""
        values = (self.baseline, self.circumference_left, self.circumference_right,
                  self.ticks_per_revolution_left, self.ticks_per_revolution_right)
        if not all(math.isfinite(v) and v > 0 for v in values):
            raise ValueError(f"geometry must be finite and positive, got {values}")

    @classmethod
    def of(cls, config: ConfigRobot) -> Geometry:
        """The geometry of an accepted Config_Robot."""
        return cls(config.baseline, config.wheel_circumference_left,
                   config.wheel_circumference_right, config.ticks_per_revolution_left,
                   config.ticks_per_revolution_right)


DEFAULT_GEOMETRY = Geometry.of(DEFAULT_ROBOT)


@dataclass(frozen=True)
class ErrorModel:
    """Noise coefficients (a profile's `[odometry]` table may set them)."""

    k_left: float = 1e-4
    """m² of variance per metre the left wheel rolls (σ 1 cm after 1 m)."""
    k_right: float = 1e-4
    gap_rate_sigma: float = 0.1
    """rad/s: σ of the turn rate assumed over a gap's missing time."""
    gap_distance_sigma: float = 0.002
    """m: σ added to a gap's distance (board float32 pose, stamp jitter)."""

    def __post_init__(self) -> None:
        """Variances cannot be negative."""
        values = (self.k_left, self.k_right, self.gap_rate_sigma, self.gap_distance_sigma)
        if not all(math.isfinite(v) and v >= 0 for v in values):
            raise ValueError(f"error model coefficients must be finite and >= 0, got {values}")


def wrap_angle(angle: float) -> float:
    """angle wrapped to (−π, π]."""
    wrapped = math.remainder(angle, math.tau)
    return math.pi if wrapped == -math.pi else wrapped


def _sinc(u: float) -> tuple[float, float]:
    """sin(u)/u and its derivative, by series near 0 (exact to float64 there)."""
    if abs(u) < 1e-3:
        u2 = u * u
        return 1.0 - u2 / 6.0 + u2 * u2 / 120.0, u * (-1.0 / 3.0 + u2 / 30.0)
    s, c = math.sin(u), math.cos(u)
    return s / u, (u * c - s) / (u * u)


class DeadReckoner:
    """Host odometry from status answers; `feed` one at a time, read the attributes after."""

    def __init__(self, geometry: Geometry = DEFAULT_GEOMETRY, *,
                 control_hz: float = CONTROL_HZ, repeated_counts: bool = True,
                 errors: ErrorModel | None = None) -> None:
        if not (math.isfinite(control_hz) and control_hz > 0):
            raise ValueError(f"control_hz must be positive, got {control_hz!r}")
        self._half_period = 0.5 / control_hz if repeated_counts else 0.0
        """T_c/2, or 0 for a firmware that does not repeat its partial counts."""
        self.errors = errors or ErrorModel()
        self._k_left, self._k_right = self.errors.k_left, self.errors.k_right
        self._pending: Geometry | None = None
        self._use(geometry)
        self.answers = 0
        self.wheel_ticks = (0.0, 0.0)
        """Ticks counted since start (left, right), repeated partial counts corrected."""
        self._prev: tuple[float, float, float, float, float] | None = None
        """Previous answer: arrival stamp, board x, y, cos θ, sin θ."""
        self._prev_rates: tuple[float, float] | None = None
        """Corrected tick rates (left, right) of the previous interval, if contiguous."""
        self.linear = self.angular = 0.0
        self._twist_inputs: tuple[float, float, float, float, float] | None = None
        self._hal_lag: float | None = None
        """s: running mean of what an interval's `delta_millis` misses (the board's stalls)."""
        self.reset()

    # ---- configuration and reset ----

    @property
    def geometry(self) -> Geometry:
        """The geometry in force (a pending one applies from the next answer)."""
        return self._geometry

    @property
    def latest_geometry(self) -> Geometry:
        """The geometry last set: the pending one if it has not applied yet."""
        return self._pending or self._geometry

    def set_geometry(self, geometry: Geometry) -> None:
        """The board accepted a new Config_Robot: use it from the next answer on."""
        self._pending = geometry

    def _use(self, geometry: Geometry) -> None:
        self._geometry = geometry
        self._m_left = geometry.circumference_left / geometry.ticks_per_revolution_left
        self._m_right = geometry.circumference_right / geometry.ticks_per_revolution_right
        self._baseline = float(geometry.baseline)

    def reset(self, x: float = 0.0, y: float = 0.0, theta: float = 0.0) -> None:
        """Set the pose (heading unwrapped from theta), clear the covariance and gap count."""
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(theta)):
            raise ValueError(f"pose must be finite, got x={x}, y={y}, theta={theta}")
        self.x, self.y = float(x), float(y)
        self.theta_unwrapped = float(theta)
        self.theta = wrap_angle(self.theta_unwrapped)
        self.gaps = 0
        self._cov = [0.0] * 6
        """Upper triangle of the (x, y, θ) covariance: xx, xy, xθ, yy, yθ, θθ."""

    # ---- its whole state, for a replay to continue from ----

    def state(self) -> dict[str, Any]:
        """Everything the next answer's update depends on, as JSON-ready values (floats
        round-trip exactly through JSON)."""
        return {"x": self.x, "y": self.y, "theta_unwrapped": self.theta_unwrapped,
                "cov": list(self._cov), "gaps": self.gaps, "answers": self.answers,
                "wheel_ticks": list(self.wheel_ticks), "linear": self.linear,
                "angular": self.angular, "half_period": self._half_period,
                "errors": asdict(self.errors), "geometry": asdict(self._geometry),
                "pending": asdict(self._pending) if self._pending else None,
                "prev": _listed(self._prev), "prev_rates": _listed(self._prev_rates),
                "twist_inputs": _listed(self._twist_inputs), "hal_lag": self._hal_lag}

    def restore(self, state: dict[str, Any]) -> None:
        """Continue from a `state()` (ValueError/KeyError/TypeError if it is not one)."""
        self.errors = ErrorModel(**state["errors"])
        self._k_left, self._k_right = self.errors.k_left, self.errors.k_right
        self._half_period = float(state["half_period"])
        self._use(Geometry(**state["geometry"]))
        self._pending = Geometry(**state["pending"]) if state["pending"] else None
        self.reset(state["x"], state["y"], state["theta_unwrapped"])
        self._cov = [float(v) for v in state["cov"]]
        self.gaps, self.answers = int(state["gaps"]), int(state["answers"])
        left, right = state["wheel_ticks"]
        self.wheel_ticks = (float(left), float(right))
        self.linear, self.angular = float(state["linear"]), float(state["angular"])
        self._prev = _tupled(state["prev"], 5)  # type: ignore[assignment]
        self._prev_rates = _tupled(state["prev_rates"], 2)  # type: ignore[assignment]
        self._twist_inputs = _tupled(state["twist_inputs"], 5)  # type: ignore[assignment]
        lag = state.get("hal_lag")  # absent from a state saved before it was kept
        self._hal_lag = None if lag is None else float(lag)

    # ---- the update ----

    def feed(self, answer: Response, stamp: float, *, lost: int = 0,
             link_up: bool = False) -> None:
        """Take one status answer that arrived at stamp (s); lost: answers missed before it.

        link_up: the first answer after the link (re)opened: its ticks count as they are,
        its `delta_millis` is ignored and the board's own velocities stand in; a gap.
        """
        if self._pending is not None:
            self._use(self._pending)
            self._pending = None
        prev = self._prev
        bx, by = answer.position_x, answer.position_y
        bc, bs = answer.orientation_x, -answer.orientation_y
        self._prev = (stamp, bx, by, bc, bs)
        self.answers += 1
        if prev is None:  # the origin is defined here: earlier ticks are not ours
            self._set_firmware_twist(answer)
            return
        since = stamp - prev[0]
        raw_left, raw_right = answer.ticks_left, answer.ticks_right
        half = self._half_period
        if link_up:
            period = 0.0
            left, right = float(raw_left), float(raw_right)  # no rate known: robot at rest
            self._prev_rates = None
        else:
            ms = answer.delta_millis
            if since * 1000.0 - ms > 32768.0:  # u16 wrap: the stamps say how many
                ms += 65536 * round((since * 1000.0 - ms) / 65536.0)
            hal = ms / 1000.0
            if since > 0.0 and not lost:
                # the board's HAL clock stops while it answers (its delta_millis lose about
                # 2.6 ms per exchange), the control timer does not: the stamps measure what
                # delta_millis misses, and its running mean is put back. Not the stamps
                # themselves: they carry the host's scheduling jitter (several ms on a busy
                # machine, where a 20 ms interval's twist then swings by half)
                lag = since - hal
                self._hal_lag = (lag if self._hal_lag is None
                                 else self._hal_lag + HAL_LAG_SMOOTHING * (lag - self._hal_lag))
            # the ticks cover delta_millis plus what the stalls took from it
            period = hal + max(0.0, self._hal_lag or 0.0)
            if half > 0.0:
                rate_left, rate_right = raw_left / (period + half), raw_right / (period + half)
                previous = self._prev_rates if not lost else None
                if previous is not None:
                    rate_left = 0.5 * (rate_left + previous[0])
                    rate_right = 0.5 * (rate_right + previous[1])
                left, right = raw_left - rate_left * half, raw_right - rate_right * half
            else:
                left, right = float(raw_left), float(raw_right)
        d_left, d_right = left * self._m_left, right * self._m_right
        self.wheel_ticks = (self.wheel_ticks[0] + left, self.wheel_ticks[1] + right)
        b = self._baseline
        if link_up:  # the board may have reset meanwhile: its pose proves nothing
            self.gaps += 1
            self._step(0.0, 0.0, self.errors.gap_distance_sigma ** 2, GAP_HEADING_FLOOR, 0.0)
        elif lost:
            self.gaps += 1
            self._bridge(prev, since - period, d_left, d_right, period,
                         bx, by, math.atan2(bs, bc))
        var_left = self._k_left * abs(d_left)
        var_right = self._k_right * abs(d_right)
        self._step((d_left + d_right) * 0.5, (d_right - d_left) / b,
                   (var_left + var_right) * 0.25, (var_left + var_right) / (b * b),
                   (var_right - var_left) / (2.0 * b))
        if period > 0.0:
            self._prev_rates = (left / period, right / period)
            self.linear = (d_left + d_right) * 0.5 / period
            self.angular = (d_right - d_left) / (b * period)
            self._twist_inputs = (var_left, var_right, left, right, period)
        else:
            self._set_firmware_twist(answer)

    def _set_firmware_twist(self, answer: Response) -> None:
        self.linear, self.angular = answer.velocity_linear, answer.velocity_angular
        self._prev_rates = None
        self._twist_inputs = None

    @property
    def twist_variance(self) -> tuple[float, float, float]:
        """Var(v), Var(ω), Cov(v, ω) of the last interval's velocity (wheel noise, tick
        quantisation, the repeated-count correction's phase noise)."""
        if self._twist_inputs is None:
            return (FIRST_ANSWER_TWIST_VARIANCE, FIRST_ANSWER_TWIST_VARIANCE, 0.0)
        var_left, var_right, left, right, period = self._twist_inputs
        full = 2.0 * self._half_period  # T_c: the partial count is r·τ, τ uniform on [0, T_c)
        wl = var_left + (1.0 / 6.0 + (left / period * full) ** 2 / 12.0) * self._m_left ** 2
        wr = var_right + (1.0 / 6.0 + (right / period * full) ** 2 / 12.0) * self._m_right ** 2
        b, p2 = self._baseline, period * period
        return ((wl + wr) * 0.25 / p2, (wl + wr) / (b * b * p2), (wr - wl) / (2.0 * b * p2))

    def _bridge(self, prev: tuple[float, float, float, float, float], missing: float,
                d_left: float, d_right: float, period: float,
                bx: float, by: float, btheta: float) -> None:
        """Move across the time no answer covered: distance from the board's pose change,
        turn from the curvature either side (or, nearly in place, the turn rate × time)."""
        missing = max(0.0, missing)
        covered = (d_left + d_right) * 0.5
        _, px, py, pc, ps = prev
        ptheta = math.atan2(ps, pc)
        turn = wrap_angle(btheta - ptheta)
        heading = ptheta + 0.5 * turn
        chord = (bx - px) * math.cos(heading) + (by - py) * math.sin(heading)
        distance = chord / _sinc(0.5 * turn)[0] - covered
        b = self._baseline
        rate_here = (d_right - d_left) / (b * period) if period > 0.0 else self.angular
        speed_here = covered / period if period > 0.0 else self.linear
        rate, speed = 0.5 * (rate_here + self.angular), 0.5 * (speed_here + self.linear)
        from_board = (math.isfinite(distance)
                      and abs(distance) <= MAX_BRIDGE_SPEED * (missing + period) + 0.05)
        if not from_board:
            distance = speed * missing
        errors = self.errors
        rate_sigma = errors.gap_rate_sigma + 0.5 * abs(rate_here - self.angular)
        if from_board and abs(speed) >= CURVATURE_MIN_SPEED:
            # the board's distance is exact and needs no clock: turn = curvature × distance
            rotation = rate / speed * distance
            duration = abs(distance / speed)
        else:  # nearly in place: the arrival stamps are all there is
            rotation = rate * missing
            duration = missing
        var_wheels = (errors.k_left + errors.k_right) * 0.5 * abs(distance)
        self._step(distance, rotation, var_wheels * 0.5 + errors.gap_distance_sigma ** 2,
                   2.0 * var_wheels / (b * b) + (rate_sigma * duration) ** 2 + GAP_HEADING_FLOOR,
                   0.0)

    def _step(self, d: float, turn: float, var_d: float, var_turn: float,
              cov_d_turn: float) -> None:
        """Move along the arc of length d turning by turn; propagate the covariance."""
        s, ds = _sinc(0.5 * turn)
        phi = self.theta_unwrapped + 0.5 * turn
        c, n = math.cos(phi), math.sin(phi)
        dx, dy = d * s * c, d * s * n
        xx, xy, xt, yy, yt, tt = self._cov
        # F Σ Fᵀ with F = [[1, 0, −dy], [0, 1, dx], [0, 0, 1]]
        xx += -2.0 * dy * xt + dy * dy * tt
        xy += -dy * yt + dx * xt - dy * dx * tt
        xt += -dy * tt
        yy += 2.0 * dx * yt + dx * dx * tt
        yt += dx * tt
        # + G Σ_u Gᵀ, G = ∂(x, y, θ)/∂(d, turn)
        gxd, gyd = s * c, s * n
        gxt = d * (0.5 * ds * c - 0.5 * s * n)
        gyt = d * (0.5 * ds * n + 0.5 * s * c)
        xx += gxd * gxd * var_d + 2.0 * gxd * gxt * cov_d_turn + gxt * gxt * var_turn
        xy += (gxd * gyd * var_d + (gxd * gyt + gxt * gyd) * cov_d_turn
               + gxt * gyt * var_turn)
        yy += gyd * gyd * var_d + 2.0 * gyd * gyt * cov_d_turn + gyt * gyt * var_turn
        xt += gxd * cov_d_turn + gxt * var_turn
        yt += gyd * cov_d_turn + gyt * var_turn
        tt += var_turn
        self._cov = [xx, xy, xt, yy, yt, tt]
        self.x += dx
        self.y += dy
        self.theta_unwrapped += turn
        self.theta = wrap_angle(self.theta_unwrapped)

    # ---- what it reports ----

    @property
    def covariance(self) -> tuple[float, ...]:
        """The (x, y, θ) covariance, 3×3 row-major."""
        xx, xy, xt, yy, yt, tt = self._cov
        return (xx, xy, xt, xy, yy, yt, xt, yt, tt)

    def pose_covariance(self) -> list[float]:
        """36 numbers, row-major over (x, y, z, roll, pitch, yaw), nav_msgs/Odometry layout."""
        xx, xy, xt, yy, yt, tt = self._cov
        out = [0.0] * 36
        out[0], out[1], out[5] = xx, xy, xt
        out[6], out[7], out[11] = xy, yy, yt
        out[30], out[31], out[35] = xt, yt, tt
        return out

    def twist_covariance(self) -> list[float]:
        """36 numbers over (vx, vy, vz, ωx, ωy, ωz); only v and ω are measured."""
        vv, ww, vw = self.twist_variance
        out = [0.0] * 36
        out[0], out[5], out[30], out[35] = vv, vw, vw, ww
        return out


def _listed(values: tuple[float, ...] | None) -> list[float] | None:
    return list(values) if values is not None else None


def _tupled(values: list[float] | None, size: int) -> tuple[float, ...] | None:
    if values is None:
        return None
    if len(values) != size:
        raise ValueError(f"expected {size} numbers, got {values!r}")
    return tuple(float(v) for v in values)
