"""The viser 3D scene: a Pioneer-3DX following the odometry pose, its trail, view-only controls.

Nothing here can move the robot: viser's websocket has no authentication, so its GUI only
changes what is shown (clear trail, follow robot, show/hide layers).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable

import numpy as np
import viser

from p3dx_web.scene.trail import PoseTrail
from protocol.geometry import yaw_quaternion

# Pioneer-3DX, REP-103 (x forward, y left, z up); the frame origin is the axle midpoint.
BODY_SIZE = (0.455, 0.381, 0.237)
BODY_CLEARANCE = 0.03
WHEEL_DIAMETER = 0.195
WHEEL_WIDTH = 0.045
CASTER_RADIUS = 0.03

ODOMETRY_COLOURS = {"body": (40, 90, 200), "wheel": (35, 35, 35), "heading": (255, 140, 0)}
TRUTH_COLOURS = {"body": (230, 60, 60), "wheel": (120, 30, 30), "heading": (230, 60, 60)}
ODOMETRY_TRAIL_COLOUR = (30, 120, 255)
TRUTH_TRAIL_COLOUR = (230, 60, 60)
FIRMWARE_TRAIL_COLOUR = (255, 150, 0)
"""The board's own pose estimate (off by default): what the firmware believes."""
TRUTH_OPACITY = 0.35
INITIAL_CAMERA_OFFSET = (-1.1, -1.1, 1.0)
"""m from the robot, behind and to its right: about 1.8 m away, so two seconds of driving at
half speed (0.75 m) spans about half the view instead of a few pixels."""
STILL_M = 0.0005
STILL_RAD = 0.001
"""A pose this close to the one drawn is drawn again: half a millimetre, 0.06°, far below a
pixel at the scene's usual distance."""
TRUTH_LABEL = "true pose (demo)"
LEGEND = ("**Blue robot**: where the odometry says it is (the server's own estimate, from the "
          "wheel ticks).  \n"
          "**Red ghost** (demo only): where the emulated robot really is; the gap between "
          "them is odometry drift, which a real robot has too but cannot show.  \n"
          "**Amber trail** (\"Show board's estimate\"): what the board itself believes; it "
          "misses every slow turn.")


def add_robot_model(
    server: viser.ViserServer, name: str, colours: dict[str, tuple[int, int, int]],
    opacity: float | None = None,
) -> viser.FrameHandle:
    """Body, two wheels, a caster and a heading arrow under one frame; move the frame only."""
    scene = server.scene
    frame = scene.add_frame(name, show_axes=False)
    length, width, height = BODY_SIZE
    scene.add_box(f"{name}/body", color=colours["body"], dimensions=BODY_SIZE, opacity=opacity,
                  position=(0.0, 0.0, BODY_CLEARANCE + height / 2.0))
    wheel_axis_y = (math.cos(math.pi / 4.0), math.sin(math.pi / 4.0), 0.0, 0.0)  # axis z onto y
    for side, sign in (("left", 1.0), ("right", -1.0)):
        scene.add_cylinder(f"{name}/wheel_{side}", radius=WHEEL_DIAMETER / 2.0,
                           height=WHEEL_WIDTH, color=colours["wheel"], opacity=opacity,
                           wxyz=wheel_axis_y,
                           position=(0.0, sign * (width + WHEEL_WIDTH) / 2.0,
                                     WHEEL_DIAMETER / 2.0))
    scene.add_icosphere(f"{name}/caster", radius=CASTER_RADIUS, color=colours["wheel"],
                        opacity=opacity, position=(-0.4 * length, 0.0, CASTER_RADIUS))
    top = BODY_CLEARANCE + height + 0.01
    scene.add_arrows(f"{name}/heading", np.array([[[0.0, 0.0, top], [0.75 * length, 0.0, top]]]),
                     colours["heading"], shaft_radius=0.015, head_radius=0.04, head_length=0.08)
    return frame


class TrailView:
    """A `PoseTrail` mirrored into viser: one line-segment node per chunk under `name`.

    Nodes are named by ring slot (chunk id mod `max_chunks`), so the chunk that pushes the
    oldest one out replaces its node by name: viser keeps a removal message per removed name
    for late joiners, and unique names would make that record grow with distance driven.
    """

    def __init__(self, server: viser.ViserServer, name: str, colour: tuple[int, int, int],
                 trail: PoseTrail, *, z: float, thickness: float) -> None:
        self.server = server
        self.name = name
        self.colour = colour
        self.trail = trail
        self.z = z
        self.thickness = thickness
        self.root = server.scene.add_frame(name, show_axes=False)
        self.chunk_handles: dict[int, viser.LineSegmentsHandle] = {}

    def node_name(self, chunk_id: int) -> str:
        """The scene node that draws a chunk."""
        return f"{self.name}/chunk_{chunk_id % self.trail.max_chunks:04d}"

    def sync(self) -> None:
        """Send changed chunks (re-adding a name replaces it) and delete removed ones."""
        changes = self.trail.take_changes()
        segments = {chunk_id: self.trail.chunk_segments(chunk_id, self.z)
                    for chunk_id in changes.updated}
        segments = {chunk_id: s for chunk_id, s in segments.items() if len(s) > 0}
        reused = {self.node_name(chunk_id) for chunk_id in segments}
        for chunk_id in changes.removed:
            handle = self.chunk_handles.pop(chunk_id, None)
            if handle is not None and self.node_name(chunk_id) not in reused:
                handle.remove()
        for chunk_id, chunk_segments in segments.items():
            self.chunk_handles[chunk_id] = self.server.scene.add_line_segments(
                self.node_name(chunk_id), chunk_segments, self.colour, thickness=self.thickness)


class _TrackedPose:
    """One robot drawn in the scene (odometry or ground truth), with its throttling state."""

    def __init__(self, frame: viser.FrameHandle | None, trail_view: TrailView) -> None:
        self.frame = frame
        self.trail_view = trail_view
        self.pose: tuple[float, float, float] | None = None
        self.frame_dirty = False
        self.trail_dirty = False
        self.frame_sent_at = -math.inf
        self.trail_sent_at = -math.inf


class RobotScene:
    """The robot, its trail and (demo mode) the emulator's ground truth in a viser server.

    `update_pose` is cheap: it stores the pose and offers it to the trail; the robot frame is
    sent at most `max_frame_rate` times a second and the newest trail chunk at most
    `max_trail_rate` times; `flush()` sends whatever is pending now.
    """

    def __init__(self, server: viser.ViserServer, *, show_truth: bool,
                 max_frame_rate: float = 30.0, max_trail_rate: float = 10.0,
                 trail_factory: Callable[[], PoseTrail] = PoseTrail,
                 clock: Callable[[], float] = time.monotonic) -> None:
        if not (max_frame_rate > 0.0 and max_trail_rate > 0.0):
            raise ValueError(f"rates must be positive, got {max_frame_rate}, {max_trail_rate}")
        self.server = server
        self.show_truth = show_truth
        self._frame_period = 1.0 / max_frame_rate
        self._trail_period = 1.0 / max_trail_rate
        self._clock = clock
        self._lock = threading.Lock()
        self._trail_visible = True
        self._truth_visible = True
        # No share button: it would publish the scene through viser's outside relay.
        server.gui.configure_theme(control_width="small", show_share_button=False)
        scene = server.scene
        scene.set_up_direction("+z")
        server.initial_camera.position = INITIAL_CAMERA_OFFSET
        server.initial_camera.look_at = (0.0, 0.0, 0.0)
        # No shadows: each frame would draw the scene again into cascaded shadow maps, which
        # in software WebGL (no GPU) costs more than the scene itself (viser's own advice).
        scene.configure_default_lights(cast_shadow=False)
        scene.add_grid("/ground", width=20.0, height=20.0, plane="xy", cell_size=0.25,
                       section_size=1.0, infinite_grid=True, shadow_opacity=0.0)
        self.odometry = _TrackedPose(
            add_robot_model(server, "/odometry/robot", ODOMETRY_COLOURS),
            TrailView(server, "/odometry/trail", ODOMETRY_TRAIL_COLOUR, trail_factory(),
                      z=0.004, thickness=0.015))
        self.firmware = _TrackedPose(
            None, TrailView(server, "/firmware/trail", FIRMWARE_TRAIL_COLOUR, trail_factory(),
                            z=0.002, thickness=0.02))
        self._firmware_visible = False
        self.firmware.trail_view.root.visible = False
        self.truth: _TrackedPose | None = None
        if show_truth:
            truth_frame = add_robot_model(server, "/truth/robot", TRUTH_COLOURS, TRUTH_OPACITY)
            scene.add_label("/truth/robot/label", TRUTH_LABEL,
                            position=(0.0, 0.0, BODY_CLEARANCE + BODY_SIZE[2] + 0.15))
            self.truth = _TrackedPose(
                truth_frame,
                TrailView(server, "/truth/trail", TRUTH_TRAIL_COLOUR, trail_factory(),
                          z=0.003, thickness=0.01))
        self._add_gui()
        server.on_client_connect(self._on_connect)

    def _on_connect(self, client: viser.ClientHandle) -> None:
        """A new client (a reload) gets the robot, its trails and the camera at once.

        Robot frames and trail chunks are scene state viser replays to every new client;
        the camera is not: "Follow robot" moves cameras only when the robot moves, so a new
        client at rest would look at the origin. It is centred on its first camera report
        (viser knows a client's camera only from then on).
        """
        centred = threading.Event()

        def first_report(_camera: viser.CameraHandle) -> None:
            if not centred.is_set():
                centred.set()
                self._centre(client)
        client.camera.on_update(first_report)

    def _centre(self, client: viser.ClientHandle) -> None:
        """Point one client's camera at the robot from the initial offset, if following."""
        with self._lock:
            pose = self.odometry.pose
            if pose is None or not self.follow_checkbox.value:
                return
            x, y, _ = pose
            dx, dy, dz = INITIAL_CAMERA_OFFSET
            client.camera.position = (x + dx, y + dy, dz)
            client.camera.look_at = (x, y, 0.0)  # after position: that one shifts look_at too

    def _add_gui(self) -> None:
        """View-only controls: nothing here reaches the robot."""
        gui = self.server.gui
        self.legend = gui.add_markdown(LEGEND) if self.truth is not None else None
        with gui.add_folder("View"):
            self.clear_button = gui.add_button("Clear trail", hint="Forget the drawn trail(s)")
            self.follow_checkbox = gui.add_checkbox("Follow robot", True,
                                                    hint="Keep the camera on the robot")
            self.trail_checkbox = gui.add_checkbox("Show trail", True)
            self.firmware_checkbox = gui.add_checkbox(
                "Show board's estimate", False,
                hint="The firmware's own pose (it misses slow turns), as a yellow trail")
            self.truth_checkbox = (gui.add_checkbox("Show ground truth", True,
                                                    hint="The emulator's true pose (demo only)")
                                   if self.truth is not None else None)
        self.clear_button.on_click(lambda _event: self.clear_trail())
        self.follow_checkbox.on_update(lambda _event: self._follow_now())
        trail_box, truth_box = self.trail_checkbox, self.truth_checkbox
        trail_box.on_update(lambda _event: self.set_trail_visible(trail_box.value))
        firmware_box = self.firmware_checkbox
        firmware_box.on_update(lambda _event: self.set_firmware_visible(firmware_box.value))
        if truth_box is not None:
            truth_box.on_update(lambda _event: self.set_truth_visible(truth_box.value))

    @property
    def trail(self) -> PoseTrail:
        """The odometry trail (pure data)."""
        return self.odometry.trail_view.trail

    @property
    def follow_robot(self) -> bool:
        """Whether clients' cameras track the odometry robot."""
        return bool(self.follow_checkbox.value)

    @follow_robot.setter
    def follow_robot(self, follow: bool) -> None:
        self.follow_checkbox.value = follow  # type: ignore[misc]  # mypy: asymmetric property

    def update_pose(self, x: float, y: float, theta: float) -> None:
        """New odometry pose (m, m, rad); ValueError (and no change) if not finite."""
        self._update(self.odometry, x, y, theta)

    def update_firmware(self, x: float, y: float, theta: float) -> None:
        """The board's own pose estimate (drawn as a trail while its toggle is on)."""
        self._update(self.firmware, x, y, theta)

    def update_truth(self, x: float, y: float, theta: float) -> None:
        """New ground-truth pose from the emulator; ignored unless built with show_truth."""
        if self.truth is None:
            _check_finite(x, y, theta)
            return
        self._update(self.truth, x, y, theta)

    def _update(self, tracked: _TrackedPose, x: float, y: float, theta: float) -> None:
        _check_finite(x, y, theta)
        with self._lock:
            if _moved(tracked.pose, (x, y, theta)):  # a robot at rest costs no scene traffic
                tracked.pose = (x, y, theta)
                tracked.frame_dirty = True
            if tracked.trail_view.trail.add(x, y, theta):
                tracked.trail_dirty = True
            self._send_due(tracked, self._clock(), force=False)

    def _send_due(self, tracked: _TrackedPose, now: float, *, force: bool) -> None:
        """Send the frame and trail if they changed and their period has passed (or forced)."""
        if tracked.frame is None:
            tracked.frame_dirty = False
        if tracked.frame_dirty and (force or now - tracked.frame_sent_at >= self._frame_period):
            assert tracked.pose is not None and tracked.frame is not None
            x, y, theta = tracked.pose
            _, _, qz, qw = yaw_quaternion(theta)
            with self.server.atomic():
                tracked.frame.position = (x, y, 0.0)
                tracked.frame.wxyz = (qw, 0.0, 0.0, qz)
            tracked.frame_dirty = False
            tracked.frame_sent_at = now
            if tracked is self.odometry and self.follow_checkbox.value:
                self._move_cameras_to(x, y)
        if tracked.trail_dirty and (force or now - tracked.trail_sent_at >= self._trail_period):
            tracked.trail_view.sync()
            tracked.trail_dirty = False
            tracked.trail_sent_at = now

    def _move_cameras_to(self, x: float, y: float) -> None:
        """Shift each client's camera so it looks at the robot, keeping its angle and distance."""
        for client in self.server.get_clients().values():
            camera = client.camera
            try:
                offset = np.array((x, y, 0.0)) - camera.look_at
                camera.position = camera.position + offset
            except AssertionError:
                continue  # this client has not reported its camera yet

    def _follow_now(self) -> None:
        """On ticking "Follow robot", centre the cameras at once, even on a robot at rest."""
        with self._lock:
            pose = self.odometry.pose
            if self.follow_checkbox.value and pose is not None:
                self._move_cameras_to(pose[0], pose[1])

    def flush(self) -> None:
        """Send any pending robot pose and trail change now, ignoring the rate limits."""
        with self._lock:
            now = self._clock()
            for tracked in self._tracked():
                self._send_due(tracked, now, force=True)

    def clear_trail(self) -> None:
        """Forget the odometry, board and ground-truth trails; the robots stay where they are."""
        with self._lock:
            for tracked in self._tracked():
                tracked.trail_view.trail.clear()
                tracked.trail_view.sync()
                tracked.trail_dirty = False

    def set_trail_visible(self, visible: bool) -> None:
        """Show or hide the trails (view only)."""
        with self._lock:
            self._trail_visible = visible
            self._apply_visibility()

    def set_firmware_visible(self, visible: bool) -> None:
        """Show or hide the board's own estimate (view only)."""
        with self._lock:
            self._firmware_visible = visible
            self._apply_visibility()

    def set_truth_visible(self, visible: bool) -> None:
        """Show or hide the ground-truth robot and its trail (view only)."""
        with self._lock:
            self._truth_visible = visible
            self._apply_visibility()

    def _apply_visibility(self) -> None:
        self.odometry.trail_view.root.visible = self._trail_visible
        self.firmware.trail_view.root.visible = self._trail_visible and self._firmware_visible
        if self.truth is not None:
            if self.truth.frame is not None:
                self.truth.frame.visible = self._truth_visible
            self.truth.trail_view.root.visible = self._trail_visible and self._truth_visible

    def _tracked(self) -> list[_TrackedPose]:
        tracked = [self.odometry, self.firmware]
        return tracked if self.truth is None else [*tracked, self.truth]


def _moved(shown: tuple[float, float, float] | None, pose: tuple[float, float, float]) -> bool:
    """Whether pose is visibly away from the one shown (STILL_M, STILL_RAD): a robot coasting
    to rest (the demo's true pose creeps by micrometres) would otherwise send a frame a few
    times a second, and every message keeps the browser drawing the scene for 250 ms."""
    if shown is None:
        return True
    return (math.hypot(pose[0] - shown[0], pose[1] - shown[1]) >= STILL_M
            or abs(math.remainder(pose[2] - shown[2], math.tau)) >= STILL_RAD)


def _check_finite(x: float, y: float, theta: float) -> None:
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(theta)):
        raise ValueError(f"pose must be finite, got x={x}, y={y}, theta={theta}")
