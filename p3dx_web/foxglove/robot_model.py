"""The robot as a `foxglove.SceneUpdate` on `/robot`, locked to base_link (live only)."""

from __future__ import annotations

from foxglove import messages as fox

from p3dx_web.recording.channels import ChannelSpec

ROBOT = "/robot"
BODY = (0.455, 0.381, 0.237)
"""m: the Pioneer-3DX's length, width and height."""
WHEEL = (0.195, 0.05, 0.195)
WHEEL_Y = 0.19


def robot_spec() -> ChannelSpec:
    """The channel the model goes out on."""
    schema = fox.SceneUpdate.get_schema()
    return ChannelSpec(ROBOT, "protobuf", schema.name, schema.encoding, schema.data)


def _cube(x: float, y: float, z: float, size: tuple[float, float, float],
          rgba: tuple[float, float, float, float]) -> fox.CubePrimitive:
    return fox.CubePrimitive(
        pose=fox.Pose(position=fox.Vector3(x=x, y=y, z=z),
                      orientation=fox.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)),
        size=fox.Vector3(x=size[0], y=size[1], z=size[2]),
        color=fox.Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3]))


def robot_model(stamp: float) -> bytes:
    """Red body and two black wheels in base_link (the axle at the origin, x forward)."""
    body = _cube(-0.05, 0.0, 0.05 + BODY[2] / 2, BODY, (0.75, 0.1, 0.1, 0.9))
    wheels = [_cube(0.0, side * WHEEL_Y, WHEEL[2] / 2, WHEEL, (0.1, 0.1, 0.1, 1.0))
              for side in (1, -1)]
    entity = fox.SceneEntity(timestamp=fox.Timestamp.from_epoch_secs(stamp),
                             frame_id="base_link", id="p3dx", frame_locked=True,
                             cubes=[body, *wheels])
    return fox.SceneUpdate(entities=[entity]).encode()
