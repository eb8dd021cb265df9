"""`RobotController`: the asyncio side of the robot — commands in, odometry and state out.

It joins the link (thread) to the arbiter and the API: velocity commands go through the
`CommandArbiter` under a lock (the link thread asks it for the next velocity each poll),
it is the link's one observer: odometry, state changes, link events (fault pin, UART errors:
every held command is dropped, zero goes out), commands on the wire, accepted configuration
and raw wire bytes become typed events on `self.bus` (`events.py`), which every output
listens to. What the server knows about the board (mode, latch, hazard, setpoint,
configuration in force) is the safety model's (`safety/model.py`, the link's supervisor);
whether anything may drive is its `blocker()`, which this module only turns into errors.
"""

from __future__ import annotations

import asyncio
import dataclasses
import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from p3dx_web.control.arbiter import (
    FOXGLOVE,
    MOTION,
    REST,
    ROS2,
    TELEOP,
    CommandArbiter,
    SourceSpec,
)
from p3dx_web.core import events
from p3dx_web.core.events import EventBus
from p3dx_web.core.settings import Settings
from p3dx_web.core.types import Twist
from p3dx_web.link.robot_link import LinkClosed, LinkEvent, RobotLink
from p3dx_web.link.supervisor import RequestVetoed
from p3dx_web.odometry.host import HostOdometry
from p3dx_web.safety import hazards
from p3dx_web.safety.hazards import Hazard
from p3dx_web.safety.knowledge import BoardState, ConfigInForce
from p3dx_web.safety.mode import STATUS_TYPES, RobotMode
from p3dx_web.safety.model import BoardModel
from protocol import (
    DEFAULT_ROBOT,
    ConfigLed,
    ConfigPid,
    ConfigRobot,
    EmergencyBegin,
    EmergencyEnd,
    Request,
    Response,
    Result,
    RunSetVelocity,
    crc_ok,
)

log = logging.getLogger(__name__)
CONFIG_KINDS: dict[type, str] = {ConfigRobot: "robot", ConfigPid: "pid", ConfigLed: "led"}


class CommandRefused(Exception):
    """The server refuses a command before the wire; `code` is the blocker's reason code."""

    def __init__(self, message: str, code: str = "refused") -> None:
        super().__init__(message)
        self.code = code


class ResetNeeded(CommandRefused):
    """A release refused before the wire: the board may drive in Config until it is reset,
    and only the operator can say it was (`board_reset`)."""


AcceptedConfig = ConfigInForce
"""The configuration in force (the safety model's): accepted, power-up defaults, or unknown."""


@dataclass(frozen=True)
class WireCommand:
    """The velocity last put on the wire and the source it came from."""

    linear: float = 0.0
    angular: float = 0.0
    source: str | None = None


class RobotController:
    """Everything the routers need: requests, commands, e-stop, latest odometry, fan-out."""

    def __init__(self, settings: Settings, link: RobotLink, loop: asyncio.AbstractEventLoop,
                 *, odometry: HostOdometry | None = None, replaying: bool = False):
        self.settings = settings
        self.replaying = replaying
        """Fed by a replay: what the link lost sight of comes from the recording's
        `OdometryOrigin`s, not from this (link-less) server's own state changes."""
        self.link = link
        assert isinstance(link.supervisor, BoardModel)
        self.model: BoardModel = link.supervisor
        """What the server knows about the board (owned by the link thread)."""
        self._loop = loop
        self._lock = threading.Lock()
        timeout = settings.command_timeout
        self.arbiter = CommandArbiter(
            {TELEOP: SourceSpec(10, timeout), FOXGLOVE: SourceSpec(9, timeout),
             MOTION: SourceSpec(8, timeout),
             ROS2: SourceSpec(7, settings.ros2_command_timeout),
             REST: SourceSpec(5, timeout)},
            max_linear=settings.max_linear,
            max_angular=settings.max_angular,
            max_linear_accel=settings.max_linear_accel,
            max_angular_accel=settings.max_angular_accel,
        )
        self._first_status = True
        """The next status answer is the first since link-up (or a power cycle)."""
        self.wire_command = WireCommand()
        self.latest_odometry: dict[str, Any] | None = None
        self.motion: dict[str, Any] | None = None
        """The current or last motion in short (`MotionRunner.summary`), on every odometry."""
        self.odometry = odometry or self._fresh_odometry()
        """The host's pose estimate: the one pose every output shows (`odometry.py`)."""
        self.driver: str | None = None
        self._release_by = "api"
        self._seq = 0
        self.bus = EventBus(loop)
        """Every output listens here (`events.Listener`); nothing else is told anything."""
        self._seen_mode = RobotMode.UNKNOWN
        self._seen_connected = False
        link.velocity_provider = self._provide_velocity
        link.velocity_unconfirmed = self._zero_again
        link.observer = self
        self.model.listener = self

    @property
    def mode(self) -> RobotMode:
        """The firmware's mode as far as the server knows."""
        return self.model.mode

    @property
    def config(self) -> ConfigInForce:
        """The configuration in force on the board (the model's)."""
        return self.model.config

    @config.setter
    def config(self, config: ConfigInForce) -> None:
        self.model.config = config

    def board_state(self) -> BoardState:
        """A snapshot of the safety model."""
        return self.model.snapshot()

    def refuse_unless_free(self) -> None:
        """Raise the model's blocker: LinkClosed (link down) or CommandRefused with its code."""
        blocker = self.model.blocker()
        if blocker is None:
            return
        if blocker.code == hazards.LINK_DOWN:
            raise LinkClosed(f"serial link {self.link.url} is down")
        raise CommandRefused(blocker.message, blocker.code)

    async def request(self, request: Request, *, urgent: bool = False) -> Response:
        """Send one request through the link and await the board's answer."""
        return await asyncio.wrap_future(self.link.submit(request, urgent=urgent))

    def state_changed(self) -> None:
        """Tell every output that mode, connection, e-stop or driver may have changed."""
        self.bus.publish(events.StateChanged(time.time(), self.model.snapshot()))

    # ---- velocity commands ----

    def command(self, source: str, linear: float, angular: float) -> asyncio.Future[Response]:
        """Record a command from source and push the arbiter's output to the wire now (not
        if the link went down meanwhile: decided before a reconnect, it must not go out)."""
        epoch = self.link.epoch
        now = self.hold(source, linear, angular)
        with self._lock:
            if self.link.epoch != epoch:  # the link dropped under it: the command is void
                self.arbiter.release(source)
                raise LinkClosed(f"serial link {self.link.url} went down")
            twist = self.arbiter.step(now)
        return self._push(twist, epoch)

    def hold(self, source: str, linear: float, angular: float) -> float:
        """Record a command from source for the next poll to send (no extra frame); its time."""
        self.refuse_unless_free()
        now = time.monotonic()
        with self._lock:
            # again under the lock a re-learn clears the arbiter under: a blocker that came
            # between the first check and here must not leave the command behind it
            self.refuse_unless_free()
            self.arbiter.command(source, linear, angular, now)
        return now

    def release(self, source: str) -> None:
        """Drop source's command at once (client gone); zero goes out if nothing else drives."""
        with self._lock:
            self.arbiter.release(source)
            if not (self.link.connected and self.mode is RobotMode.RUN):
                return  # stepping now would spend the pending zero where nothing is sent
            twist = self.arbiter.step(time.monotonic())
        self._push(twist).add_done_callback(_consume)

    def _push(self, twist: Twist | None, epoch: int | None = None) -> asyncio.Future[Response]:
        if twist is None:
            done: asyncio.Future[Response] = self._loop.create_future()
            done.set_result(Response(result=Result.Ok))
            return done
        return asyncio.wrap_future(self.link.set_velocity(twist, epoch))

    def _zero_again(self) -> None:
        with self._lock:
            self.arbiter.mark_zero_pending()

    def _provide_velocity(self, now: float) -> Twist | None:
        with self._lock:
            return self.arbiter.step(now)

    # ---- emergency ----

    async def emergency(self, active: bool, source: str, *,
                        board_reset: bool = False) -> Response | None:
        """Latch the e-stop (Emergency_Begin ahead of all) or release it (Emergency_End).

        Latching answers None when the link is down: the latch holds on the server and
        Emergency_Begin goes out first when the link returns. board_reset: the operator
        says the board was reset since it left Run by itself (only then is it released
        into Config). The release itself is the model's, when the answer comes."""
        if active:
            self.model.latch_by(source)
            self._latched(source)
            if self.link.connected and self.mode is RobotMode.RUN:
                # Zero first: the firmware keeps its setpoint through Emergency, and its motors
                # button or the user button's long press would restart the wheels at it.
                consume(asyncio.wrap_future(
                    self.link.submit(RunSetVelocity(0.0, 0.0), urgent=True)))
            try:
                return await self.request(EmergencyBegin(), urgent=True)
            except LinkClosed:
                log.warning("e-stop latched with the link down: Emergency_Begin goes out "
                            "first when it returns")
                return None
        if not self.link.connected:
            raise LinkClosed("the serial link is down; the e-stop stays latched")
        if board_reset:
            await asyncio.wrap_future(self.link.run_on_link(self.model.board_was_reset,
                                                            relearn=False))
        veto = self.model.vetoes(EmergencyEnd())  # the rule the link applies again at send
        if veto is not None:
            # Emergency_End would restart its motors in Config, at the old setpoint.
            raise ResetNeeded(f"{veto} Nothing was sent: release from the "
                              "dashboard, or POST /api/emergency with board_reset: true.")
        self._release_by = source
        self.model.arm_release()
        try:
            return await self.request(EmergencyEnd(), urgent=True)
        except RequestVetoed as exc:  # the board may drive in Config since it was queued
            raise ResetNeeded(f"{exc} Nothing was sent: release from the dashboard, or POST "
                              "/api/emergency with board_reset: true.") from None

    def _latched(self, source: str) -> None:
        with self._lock:
            self.arbiter.clear()
            self.arbiter.mark_zero_pending()
        self.link.drop_velocity()
        log.warning("e-stop latched by %s", source)
        self.bus.publish(events.EstopChanged(time.time(), True, source))
        self._loop.call_soon_threadsafe(self.state_changed)

    # ---- the model's listener (link thread) ----

    def on_latch(self, latched: bool, by: str, hazard: Hazard | None) -> None:
        """The model latched for the board (by `firmware`), or released on an answer."""
        stamp = time.time()
        if latched:
            self._latched(by)
            if hazard is not None:
                self._notice("estop_latched", hazard.message, stamp)
            return
        with self._lock:
            self.arbiter.clear()
        who = getattr(self, "_release_by", by)
        log.warning("e-stop released by %s", who)
        self.bus.publish(events.EstopChanged(stamp, False, who))
        self._loop.call_soon_threadsafe(self.state_changed)

    def on_notice(self, kind: str, message: str) -> None:
        """Something the operator must be told."""
        self._notice(kind, message, time.time())
        self._loop.call_soon_threadsafe(self.state_changed)

    def on_changed(self) -> None:
        """Something shown changed (wheels, configuration in force)."""
        self._loop.call_soon_threadsafe(self.state_changed)

    def _notice(self, kind: str, message: str, stamp: float) -> None:
        """Tell the operator (an event on /ws/teleop) something the server did or found."""
        self.bus.publish(events.LinkNotice(stamp, {"kind": kind, "message": message,
                                                   "stamp": stamp}))

    def _fresh_odometry(self) -> HostOdometry:
        return HostOdometry(DEFAULT_ROBOT, control_hz=self.settings.control_hz,
                            repeated_counts=self.settings.counts_repeat)

    def start_over(self, config: AcceptedConfig, after_link_up: bool) -> None:
        """A replay plays from its start again: the configuration the recording started
        with, a fresh host estimate (an origin restores the recorded one), and whether its
        first status follows a link-up (delta_millis dropped)."""
        self.config = config
        self.odometry = self._fresh_odometry()
        self.odometry.on_config(config.robot)
        self._first_status, self._seq = after_link_up, 0
        self.latest_odometry = None
        if after_link_up:
            self.odometry.on_link_up()

    async def power_cycle(self, power_cycle: Callable[[], object]) -> None:
        """Power-cycle the (emulated) board on the link thread; the link then re-learns it."""
        def action() -> None:
            power_cycle()
            self.model.powered_up()
            self._first_status = True
            self.odometry.on_link_up()  # the board's counts restart from zero
            self.publish_origin("power_cycle")
            log.warning("the board was power-cycled: re-learning its mode")

        await asyncio.wrap_future(self.link.run_on_link(action))
        self.state_changed()

    def warnings(self) -> list[str]:
        """What the operator must know before expecting the robot to move."""
        return self.model.warnings()

    def emergency_state(self) -> dict[str, Any]:
        """The e-stop as the API shows it: active (latched or firmware in Emergency)."""
        latch = self.model.latch
        in_emergency = self.mode is RobotMode.EMERGENCY
        source = latch.source or ("firmware" if in_emergency else None)
        return {"active": latch.latched or in_emergency, "latched": latch.latched,
                "source": source}

    # ---- the link's observer (link thread) ----

    def on_exchange(self, request: Request, answer: Response | None, stamp: float,
                    source: str | None = None) -> None:
        """Config accepted, command on the wire, odometry: each becomes an event (source: a
        replay's recorded source of a velocity command; live, the arbiter knows it)."""
        if self.bus.wants(events.Exchange):
            self.bus.publish(events.Exchange(stamp, request, answer))
        if answer is None:
            if request.type in STATUS_TYPES and self.model.tracker.mode is RobotMode.RUN:
                self.odometry.on_lost(stamp)  # the board may have answered; counts restarted
            return
        ok = answer.result == Result.Ok
        kind = CONFIG_KINDS.get(type(request))
        if ok and kind is not None:
            if self.replaying:  # live, the model learnt it from the link's exchange
                self.model.config.accept(kind, request)  # type: ignore[arg-type]
            if isinstance(request, ConfigRobot):
                self.odometry.on_config(request)
            self.bus.publish(events.ConfigAccepted(stamp, kind,  # type: ignore[arg-type]
                                                   _fields(request)))
        if isinstance(request, RunSetVelocity) and ok:  # what the board was seen to accept
            if source is None:
                with self._lock:
                    output, output_source = self.arbiter.output, self.arbiter.output_source
                mine = (request.linear, request.angular) == (output.linear, output.angular)
                source = output_source if mine else "server"
            self.wire_command = WireCommand(request.linear, request.angular, source)
            self.bus.publish(events.CommandSent(stamp, request.linear, request.angular,
                                                self.wire_command.source))
        if ok and request.type in STATUS_TYPES:
            self._on_status(answer, stamp)

    def on_state(self) -> None:
        """The link came up, went down, or the mode changed: zero, and tell the outputs."""
        lost_sight = False
        if not self.link.connected or self.link.mode is not RobotMode.RUN:
            lost_sight = self._odometry_continuity(self.mode)
            with self._lock:
                self.arbiter.clear()  # nothing resumes by itself after this
                self.arbiter.mark_zero_pending()
            self.link.drop_velocity()
        stamp = time.time()
        connected, mode = self.link.connected, self.mode
        if connected != self._seen_connected:
            self._seen_connected = connected
            if connected:
                self._first_status = lost_sight = True
            self.bus.publish(events.LinkStatus(stamp, connected, self.link.url,
                                               None if connected else self.link.last_error))
        if mode is not self._seen_mode:
            previous, self._seen_mode = self._seen_mode, mode
            self.bus.publish(events.ModeChanged(stamp, mode.value, previous.value))
        if lost_sight:
            self.publish_origin("lost_sight")
        self.bus.publish(events.StateChanged(stamp, self.model.snapshot()))

    def _odometry_continuity(self, mode: RobotMode) -> bool:
        """What the next status answer continues from, by what the server lost sight of;
        whether it changed (a replay takes this from the recording instead)."""
        if self.replaying:
            return False
        if mode is RobotMode.CONFIG:
            self.odometry.on_link_up()  # ModeChange_Run restarts the counts; ms are unknown
            return True
        if mode is RobotMode.UNKNOWN:
            # down or stalled: answers may be gone; the board's pose bridges them (a board
            # that was reset meanwhile goes through Config, and on_link_up wins)
            self.odometry.on_lost()
            return True
        return False

    def origin(self, reason: str, stamp: float | None = None) -> events.OdometryOrigin:
        """The host estimate's whole state now, and what a replay needs beside it."""
        return events.OdometryOrigin(time.time() if stamp is None else stamp, reason,
                                     self.odometry.state(), self.mode.value, self._first_status,
                                     self._seq)

    def publish_origin(self, reason: str) -> None:
        """Tell a recorder the host estimate's whole state (`events.OdometryOrigin`)."""
        if self.bus.wants(events.OdometryOrigin):
            self.bus.publish(self.origin(reason))

    def publish_latest_odometry(self) -> None:
        """Publish the latest odometry message again (a replay's seek: show where it was)."""
        message = self.latest_odometry
        if message is not None:
            self.bus.publish(events.Odometry(message["stamp"], message))

    def restore_origin(self, origin: events.OdometryOrigin) -> None:
        """A replay reached a recorded origin: continue the estimate from it."""
        self.odometry.restore(origin.state)
        self._first_status, self._seq = origin.first_status, origin.seq

    def on_unsolicited(self, event: LinkEvent) -> None:
        """The fault pin stopped the motors for good, a UART error for one control tick only
        (the link sends zero after it): either way no held command resumes by itself."""
        with self._lock:
            self.arbiter.clear()
            self.arbiter.mark_zero_pending()
        self.bus.publish(events.LinkNotice(event.stamp, event.as_dict()))

    def on_wire(self, direction: str, data: bytes) -> None:
        """Raw bytes, published only while some output (a recorder) wants them."""
        if not self.bus.wants(events.WireFrame):
            return
        ok = direction == "tx" or crc_ok(data)
        self.bus.publish(events.WireFrame(time.time(), direction,  # type: ignore[arg-type]
                                          data, ok))

    def _on_status(self, status: Response, stamp: float) -> None:
        self._seq += 1
        message = self.odometry.on_status(status, stamp, self._seq)
        if self._first_status:  # counted from the board's reset (firmware.md item 6)
            self._first_status = False
            message["delta_ms"] = None
        command = self.wire_command
        message["command"] = {"linear": command.linear, "angular": command.angular,
                              "source": command.source}
        message["motion"] = self.motion
        self.latest_odometry = message
        self.bus.publish(events.Odometry(stamp, message))


def _fields(request: Request) -> dict[str, Any]:
    """A config request's fields by their firmware names."""
    return dataclasses.asdict(request)


def _consume(future: asyncio.Future[Response]) -> None:
    """Retrieve a fire-and-forget command's outcome (a link error is already in the state)."""
    if not future.cancelled():
        future.exception()


def consume(future: asyncio.Future[Response]) -> None:
    """Mark future as fire-and-forget: its failure is not an unhandled error."""
    future.add_done_callback(_consume)
