"""`RobotController`: the asyncio side of the robot — commands in, odometry and state out.

It joins the link (thread) to the arbiter and the API: velocity commands go through the
`CommandArbiter` under a lock (the link thread asks it for the next velocity each poll),
answers update the last accepted config, and it is the link's one observer: odometry, state
changes, link events (fault pin, UART errors: every held command is dropped, zero goes out),
commands on the wire, accepted configuration and raw wire bytes become typed events on
`self.bus` (`events.py`), which every output listens to.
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
from p3dx_web.odometry.host import HostOdometry
from p3dx_web.safety.firmware_guard import BoardHealth
from p3dx_web.safety.followups import MAY_DRIVE_REASONS
from p3dx_web.safety.mode import STATUS_TYPES, RobotMode
from protocol import (
    DEFAULT_LED,
    DEFAULT_PID,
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
    """The server refuses a velocity command before the wire (not in Run, e-stop latched)."""


class ResetNeeded(CommandRefused):
    """A release refused before the wire: the board may drive in Config until it is reset,
    and only the operator can say it was (`board_reset`)."""


@dataclass
class AcceptedConfig:
    """What the firmware last accepted (it cannot be read back); power-up defaults at first."""

    robot: ConfigRobot = DEFAULT_ROBOT
    pid: ConfigPid = DEFAULT_PID
    led: ConfigLed = DEFAULT_LED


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
        self.config = AcceptedConfig()
        self.health = BoardHealth()
        self._first_status = True
        """The next status answer is the first since link-up (or a power cycle)."""
        self.wire_command = WireCommand()
        self.latest_odometry: dict[str, Any] | None = None
        self.motion: dict[str, Any] | None = None
        """The current or last motion in short (`MotionRunner.summary`), on every odometry."""
        self.odometry = odometry or self._fresh_odometry()
        """The host's pose estimate: the one pose every output shows (`odometry.py`)."""
        self.latch_source: str | None = None
        self._latches = 0
        """Counts latches, so a release racing a newer latch does not undo it."""
        self.driver: str | None = None
        self._seq = 0
        self.bus = EventBus(loop)
        """Every output listens here (`events.Listener`); nothing else is told anything."""
        self._seen_mode = RobotMode.UNKNOWN
        self._seen_connected = False
        link.velocity_provider = self._provide_velocity
        link.velocity_unconfirmed = self._zero_again
        link.estop_requested = self._on_link_latched
        link.observer = self

    @property
    def mode(self) -> RobotMode:
        """The firmware's mode as far as the server knows."""
        return self.link.mode if self.link.connected else RobotMode.UNKNOWN

    async def request(self, request: Request, *, urgent: bool = False) -> Response:
        """Send one request through the link and await the board's answer."""
        return await asyncio.wrap_future(self.link.submit(request, urgent=urgent))

    def state_changed(self) -> None:
        """Tell every output that mode, connection, e-stop or driver may have changed."""
        self.bus.publish(events.StateChanged(time.time()))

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
        if self.arbiter.latched:
            raise CommandRefused("the emergency stop is latched; release it first")
        if not self.link.connected:
            raise LinkClosed(f"serial link {self.link.url} is down")
        if self.mode is not RobotMode.RUN:
            raise CommandRefused(f"velocity needs Run mode; the robot is in {self.mode.value}")
        if self.health.needs_reset is not None:
            raise CommandRefused(self.health.needs_reset)
        now = time.monotonic()
        with self._lock:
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
        into Config)."""
        if active:
            with self._lock:
                self.arbiter.latch()
                self._latches += 1
            self.link.estop_latched = True
            self.link.drop_velocity()
            self.latch_source = source
            log.warning("e-stop latched by %s", source)
            self.bus.publish(events.EstopChanged(time.time(), True, source))
            self._loop.call_soon(self.state_changed)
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
        latches = self._latches  # a latch made while this is under way stands
        if board_reset:
            await asyncio.wrap_future(self.link.run_on_link(self._board_was_reset,
                                                            relearn=False))
        elif self.health.needs_reset in MAY_DRIVE_REASONS:
            # Emergency_End would restart its motors in Config, at the old setpoint.
            raise ResetNeeded(f"{self.health.needs_reset} Nothing was sent: release from the "
                              "dashboard, or POST /api/emergency with board_reset: true.")
        answer = await self.request(EmergencyEnd(), urgent=True)
        with self._lock:
            if self._latches != latches:  # someone latched again meanwhile: that one stands
                return answer
            self.arbiter.unlatch()
        self.link.estop_latched = False
        self.latch_source = None
        log.warning("e-stop released by %s (%s)", source, Result(answer.result).name)
        self.bus.publish(events.EstopChanged(time.time(), False, source))
        self.state_changed()
        return answer

    def _board_was_reset(self) -> None:
        """(link thread) The operator reset the board: forget that it left Run by itself."""
        self.link.followups.forget_left_run()
        if self.health.needs_reset in MAY_DRIVE_REASONS:
            self.health.needs_reset = None
        log.warning("the operator says the board was reset")

    def _on_link_latched(self, reason: str, needs_reset: bool) -> None:
        """The link latched the e-stop by itself (the board left Run): latch here too."""
        if needs_reset:
            self.health.needs_reset = reason
        with self._lock:
            self.arbiter.latch()
            self._latches += 1
        self.latch_source = "firmware"
        stamp = time.time()
        self.bus.publish(events.EstopChanged(stamp, True, "firmware"))
        self._notice("estop_latched", reason, stamp)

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
            self.config = AcceptedConfig()
            self.health.powered_up()
            self.link.followups.left_run_by_itself = False
            self._first_status = True
            self.odometry.on_link_up()  # the board's counts restart from zero
            self.publish_origin("power_cycle")
            log.warning("the board was power-cycled: re-learning its mode")

        await asyncio.wrap_future(self.link.run_on_link(action))
        self.state_changed()

    def warnings(self) -> list[str]:
        """What the operator must know before expecting the robot to move."""
        return [w for w in (self.health.needs_reset, self.health.warning) if w]

    def emergency_state(self) -> dict[str, Any]:
        """The e-stop as the API shows it: active (latched or firmware in Emergency)."""
        in_emergency = self.mode is RobotMode.EMERGENCY
        source = self.latch_source or ("firmware" if in_emergency else None)
        return {"active": self.arbiter.latched or in_emergency,
                "latched": self.arbiter.latched, "source": source}

    # ---- the link's observer (link thread) ----

    def on_exchange(self, request: Request, answer: Response | None, stamp: float,
                    source: str | None = None) -> None:
        """Config accepted, command on the wire, odometry: each becomes an event (source: a
        replay's recorded source of a velocity command; live, the arbiter knows it)."""
        if self.bus.wants(events.Exchange):
            self.bus.publish(events.Exchange(stamp, request, answer))
        if answer is None:
            if request.type in STATUS_TYPES and self.link.mode is RobotMode.RUN:
                self.odometry.on_lost(stamp)  # the board may have answered; counts restarted
            return
        reason = self.health.observe(request, answer)
        if reason is not None:
            log.error("%s", reason)
            self._notice("board_needs_reset", reason, stamp)
        ok = answer.result == Result.Ok
        kind = CONFIG_KINDS.get(type(request))
        if ok and kind is not None:
            setattr(self.config, kind, request)
            if isinstance(request, ConfigRobot):
                self.odometry.on_config(request)
            self.bus.publish(events.ConfigAccepted(stamp, kind,  # type: ignore[arg-type]
                                                   _fields(request)))
        if isinstance(request, RunSetVelocity):
            if source is None:
                with self._lock:
                    output, output_source = self.arbiter.output, self.arbiter.output_source
                mine = (request.linear, request.angular) == (output.linear, output.angular)
                source = output_source if mine else "server"
            self.wire_command = WireCommand(request.linear, request.angular, source)
            if ok:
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
        may_drive = self.link.followups.left_run_by_itself
        self.health.seen_in(mode, may_drive)
        if not may_drive and self.health.needs_reset in MAY_DRIVE_REASONS:
            self.health.needs_reset = None
        if connected != self._seen_connected:
            self._seen_connected = connected
            if connected:  # a new link: what was set on the board before is not known
                self.health.lost_track()
                self._first_status = lost_sight = True
            self.bus.publish(events.LinkStatus(stamp, connected, self.link.url,
                                               None if connected else self.link.last_error))
        if mode is not self._seen_mode:
            previous, self._seen_mode = self._seen_mode, mode
            self.bus.publish(events.ModeChanged(stamp, mode.value, previous.value))
        if lost_sight:
            self.publish_origin("lost_sight")
        self.bus.publish(events.StateChanged(stamp))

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
