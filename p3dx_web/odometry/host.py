"""`HostOdometry`: the server's one pose, a `DeadReckoner` fed from the link, as API messages.

The link thread calls `on_status`, `on_lost` (a status exchange drew no answer, or the link
went down or stalled), `on_link_up` (the board went through Config) and `on_config` (an
accepted Config_Robot); the API calls `reset`. A lock keeps a reset from landing inside an
update. The board's own pose stays in every message as `"firmware"`: it misses every turn
step under 0.005 rad.

The host pose is known in every mode (the origin before any status, else where the last one
left it, or a reset), so there is always an odometry message: `current` gives the latest
status message while it is fresh, and past `stale_after` without one (three poll periods) a
held message: the pose now, `twist` null (not measured: the board may still move, its
motors button drives it in Emergency), `stale` true and `age` (s since the last status
answer, null before the first). Every message says `stale`.
"""

from __future__ import annotations

import logging
import math
import threading
from typing import Any

from p3dx_web.core.types import Pose
from p3dx_web.odometry.reckoner import CONTROL_HZ, DeadReckoner, ErrorModel, Geometry
from protocol import ConfigRobot, Response, heading_from_orientation, yaw_quaternion

log = logging.getLogger(__name__)


class HostOdometry:
    """Thread-safe owner of the reckoner; builds the odometry message of each answer."""

    def __init__(self, robot: ConfigRobot, *, control_hz: float = CONTROL_HZ,
                 repeated_counts: bool = True, errors: ErrorModel | None = None) -> None:
        self._lock = threading.Lock()
        self.reckoner = DeadReckoner(Geometry.of(robot), control_hz=control_hz,
                                     repeated_counts=repeated_counts, errors=errors)
        self._lost = 0
        self._link_up = False
        self.lost_total = 0
        """Status exchanges that drew no answer since start (the gaps count is since reset)."""
        self.resets = 0
        """How many times the host pose was reset (each starts a new odom frame)."""
        self.last_input: float | None = None
        """Stamp of the last exchange that moved the estimate (an answer, or a lost one)."""

    def on_config(self, robot: ConfigRobot) -> None:
        """The board accepted this geometry: it applies from the next answer."""
        with self._lock:
            self.reckoner.set_geometry(Geometry.of(robot))

    def on_lost(self, stamp: float | None = None) -> None:
        """A status exchange in Run (at stamp) drew no (good) answer, or (stamp None) the link
        went down or stalled: the board may have restarted its counts; bridge to the next."""
        with self._lock:
            self._lost += 1
            if stamp is not None:
                self.lost_total += 1
                self.last_input = stamp

    def on_link_up(self) -> None:
        """The board went through Config (ModeChange_Run restarts its counts): the next
        answer's ticks count as they are, its `delta_millis` is not believed."""
        with self._lock:
            self._link_up = True

    def on_status(self, status: Response, stamp: float, seq: int) -> dict[str, Any]:
        """Feed one status answer; the API's odometry message for it."""
        with self._lock:
            lost, self._lost = self._lost, 0
            link_up, self._link_up = self._link_up, False
            self.last_input = stamp
            try:
                self.reckoner.feed(status, stamp, lost=lost, link_up=link_up)
            except (ArithmeticError, ValueError):  # never stop the link over one odd answer
                log.exception("odometry: answer %s not taken", status)
            message = odometry_message(self.reckoner, status, stamp, seq)
            message["resets"] = self.resets
            return message

    def held(self, now: float, latest: dict[str, Any] | None) -> dict[str, Any]:
        """The odometry message with no fresh status: the host pose now, no twist, stale;
        the board's pose and the sequence number as the latest status message left them."""
        with self._lock:
            reckoner = self.reckoner
            pose = pose_message(reckoner)
            gaps, resets = reckoner.gaps, self.resets
        last = None if latest is None else float(latest["stamp"])
        return {
            "stamp": now,
            "seq": 0 if latest is None else latest["seq"],
            "frame_id": "odom",
            "child_frame_id": "base_link",
            "pose": pose,
            "twist": None,
            "firmware": None if latest is None else latest["firmware"],
            "ticks": None,
            "delta_ms": None,
            "gaps": gaps,
            "resets": resets,
            "stale": True,
            "age": None if last is None else max(0.0, now - last),
            "last_status": last,
        }

    def current(self, now: float, latest: dict[str, Any] | None,
                stale_after: float) -> dict[str, Any]:
        """latest (with its `age`) while it is at most stale_after s old, else `held`."""
        if latest is not None:
            age = max(0.0, now - float(latest["stamp"]))
            if age <= stale_after:
                return {**latest, "age": age}
        return self.held(now, latest)

    def state(self) -> dict[str, Any]:
        """The whole estimate, JSON-ready: a replay continues from it exactly (`restore`);
        `after` is the stamp of the last exchange it has taken in (None: none yet)."""
        with self._lock:
            return {"after": self.last_input, "reckoner": self.reckoner.state(),
                    "lost": self._lost, "link_up": self._link_up,
                    "lost_total": self.lost_total, "resets": self.resets}

    def restore(self, state: dict[str, Any]) -> None:
        """Continue from a `state()` (ValueError, KeyError or TypeError, and nothing changed,
        if it is not one)."""
        reckoner = DeadReckoner()
        reckoner.restore(state["reckoner"])
        counts = (int(state["lost"]), bool(state["link_up"]), int(state["lost_total"]),
                  int(state["resets"]))
        after = None if state["after"] is None else float(state["after"])
        with self._lock:
            self.reckoner = reckoner
            self._lost, self._link_up, self.lost_total, self.resets = counts
            self.last_input = after

    def reset(self, x: float = 0.0, y: float = 0.0, theta: float = 0.0) -> Pose:
        """Set the host pose and clear its covariance and gap count (the board's pose stays)."""
        with self._lock:
            self.reckoner.reset(x, y, theta)
            self.resets += 1
            return Pose(self.reckoner.x, self.reckoner.y, self.reckoner.theta)


def pose_message(reckoner: DeadReckoner) -> dict[str, Any]:
    """The host's pose as the odometry message carries it (fresh or held)."""
    theta = reckoner.theta
    _, _, qz, qw = yaw_quaternion(theta)
    return {"x": reckoner.x, "y": reckoner.y, "theta": theta,
            "theta_unwrapped": reckoner.theta_unwrapped,
            "orientation": {"x": 0.0, "y": 0.0, "z": qz, "w": qw},
            "covariance": reckoner.pose_covariance()}


def odometry_message(reckoner: DeadReckoner, status: Response, stamp: float,
                     seq: int) -> dict[str, Any]:
    """The API's odometry message (REP-103): the host's pose and twist, the board's beside."""
    return {
        "stamp": stamp,
        "seq": seq,
        "frame_id": "odom",
        "child_frame_id": "base_link",
        "pose": pose_message(reckoner),
        "twist": {"linear": reckoner.linear, "angular": reckoner.angular,
                  "covariance": reckoner.twist_covariance()},
        "firmware": {"x": status.position_x, "y": status.position_y,
                     "theta": heading_from_orientation(status.orientation_x,
                                                       status.orientation_y) + 0.0,
                     "linear": status.velocity_linear, "angular": status.velocity_angular},
        "ticks": {"left": status.ticks_left, "right": status.ticks_right},
        "delta_ms": status.delta_millis,
        "gaps": reckoner.gaps,
        "stale": False,
    }


def repeats_counts(physics: Any) -> bool:
    """Whether an emulated board (its `EmulatorConfig`) repeats partial counts: the stock
    firmware does (firmware.md item 5), a fixed one or an emulator without the model does not."""
    return getattr(physics, "firmware", None) == "stock"


class TruthFrame:
    """The emulator's true pose in the odom frame of the last reset (demo only)."""

    def __init__(self) -> None:
        self._origin = (0.0, 0.0, 0.0)
        """(x, y, θ) of the transform from the emulator's world to the odom frame."""

    def rebase(self, truth: Pose, pose: Pose) -> None:
        """At a reset: the true pose now is the host's new pose in the odom frame."""
        turn = pose.theta - truth.theta
        c, s = math.cos(turn), math.sin(turn)
        self._origin = (pose.x - (c * truth.x - s * truth.y),
                        pose.y - (s * truth.x + c * truth.y), turn)

    def apply(self, truth: Pose) -> Pose:
        """A true pose from the emulator's world, in the odom frame."""
        ox, oy, turn = self._origin
        c, s = math.cos(turn), math.sin(turn)
        theta = math.remainder(truth.theta + turn, math.tau)
        return Pose(ox + c * truth.x - s * truth.y, oy + s * truth.x + c * truth.y,
                    math.pi if theta == -math.pi else theta)
