"""Encode typed messages into 41-byte frames and decode frames back.

Frame layout (little-endian, packed)::

    offset 0    1 byte   type
    offset 1    4 bytes  crc   (CRC-32/MPEG-2 of all 41 bytes with this field zeroed)
    offset 5   36 bytes  body  (a union chosen by type; unused bytes are zero)
"""

from __future__ import annotations

import math
import struct
import zlib
from typing import Any

from .crc import _REVERSE_BYTE, crc32_mpeg2
from .errors import CrcError, FrameLengthError, UnknownTypeError
from .float32 import float32_nan_bits, float32_nan_from_bits, float_fields
from .messages import (
    ConfigLed,
    ConfigPid,
    ConfigRobot,
    EmergencyBegin,
    EmergencyEnd,
    Message,
    MessageType,
    ModeChangeConfig,
    ModeChangeRun,
    PidConstants,
    Response,
    Result,
    RunGetStatus,
    RunSetVelocity,
)

FRAME_SIZE = 41
HEADER_SIZE = 5
BODY_SIZE = 36
CRC_SKIP = 0xFFFFFFFF
"""A crc field of 0xFFFFFFFF makes the firmware skip the check (the original ROS node's habit)."""

_HEADER = struct.Struct("<BI")
_BODY_FORMATS: dict[MessageType, struct.Struct] = {
    MessageType.Config_Robot: struct.Struct("<fffII"),
    MessageType.Config_PID: struct.Struct("<9f"),
    MessageType.Config_LED: struct.Struct("<fffI"),
    MessageType.Run_SetVelocity: struct.Struct("<ff"),
    MessageType.Response: struct.Struct("<ii6fHB"),
    MessageType.None_: struct.Struct("<ii6fHB"),
}
_EMPTY: dict[MessageType, type] = {
    MessageType.ModeChange_Config: ModeChangeConfig,
    MessageType.ModeChange_Run: ModeChangeRun,
    MessageType.Run_GetStatus: RunGetStatus,
    MessageType.Emergency_Begin: EmergencyBegin,
    MessageType.Emergency_End: EmergencyEnd,
}
_ZERO_BODY = bytes(BODY_SIZE)
_FLOAT_FIELDS = {kind: float_fields(fmt) for kind, fmt in _BODY_FORMATS.items()}
_RESPONSE_TYPES = (MessageType.Response, MessageType.None_)
_TYPE_BY_ID: dict[int, MessageType] = {int(kind): kind for kind in MessageType}
_RESULT_BY_CODE: dict[int, Result] = {int(result): result for result in Result}
_RESPONSE_BODY = _BODY_FORMATS[MessageType.Response]
_HEADER_STATE = [zlib.crc32(bytes((_REVERSE_BYTE[type_id], 0, 0, 0, 0))) for type_id in range(256)]
"""zlib's CRC state after a bit-reversed type byte and a zeroed crc field, by type byte."""


def _body_values(message: Message) -> tuple[Any, ...]:
    """The body fields of message, in wire order."""
    if isinstance(message, ConfigRobot):
        return (
            message.baseline,
            message.wheel_circumference_left,
            message.wheel_circumference_right,
            message.ticks_per_revolution_left,
            message.ticks_per_revolution_right,
        )
    if isinstance(message, ConfigPid):
        return tuple(
            getattr(pid, gain)
            for pid in (message.left, message.right, message.cross)
            for gain in ("proportional", "integral", "derivative")
        )
    if isinstance(message, ConfigLed):
        return (
            message.voltage_red,
            message.voltage_orange,
            message.voltage_hysteresis,
            message.update_period,
        )
    if isinstance(message, RunSetVelocity):
        return (message.linear, message.angular)
    if isinstance(message, Response):
        return (
            message.ticks_left,
            message.ticks_right,
            message.position_x,
            message.position_y,
            message.orientation_x,
            message.orientation_y,
            message.velocity_linear,
            message.velocity_angular,
            message.delta_millis,
            int(message.result),
        )
    return ()


def encode_body(message: Message) -> bytes:
    """The 36-byte body of message; ValueError if a field does not fit its wire type."""
    if isinstance(message, Response) and message.type not in _RESPONSE_TYPES:
        raise ValueError(f"Response: type must be Response or None_, not {message.type!r}")
    fmt = _BODY_FORMATS.get(message.type)
    if fmt is None:
        return _ZERO_BODY
    values = _body_values(message)
    try:
        packed = bytearray(fmt.pack(*values))
    except (struct.error, OverflowError) as exc:
        raise ValueError(f"{type(message).__name__}: a field does not fit the wire: {exc}") from exc
    for index, offset in _FLOAT_FIELDS[message.type]:
        if math.isnan(values[index]):  # struct would quiet a signalling NaN
            packed[offset : offset + 4] = float32_nan_bits(values[index]).to_bytes(4, "little")
    return bytes(packed) + bytes(BODY_SIZE - len(packed))


def frame_crc(frame: bytes) -> int:
    """CRC of a 41-byte frame computed with its crc field taken as zero."""
    return crc32_mpeg2(frame[:1] + b"\0\0\0\0" + frame[HEADER_SIZE:FRAME_SIZE])


def crc_matches(frame: bytes | bytearray) -> bool:
    """crc_field(frame) == frame_crc(frame) for a 41-byte frame, in one pass through zlib."""
    # CRC-32/MPEG-2 is zlib's reflected CRC-32 on bit-reversed bytes, bit-reversed; comparing
    # in the reflected domain reverses the carried field instead of the computed value.
    mirrored = frame.translate(_REVERSE_BYTE)
    raw = zlib.crc32(mirrored[HEADER_SIZE:FRAME_SIZE], _HEADER_STATE[frame[0]]) ^ 0xFFFFFFFF
    return raw == int.from_bytes(mirrored[1:HEADER_SIZE], "big")


def encode(message: Message, *, crc: bool = True) -> bytes:
    """Return the 41-byte frame; crc=False writes 0xFFFFFFFF (the firmware skips the check)."""
    body = encode_body(message)
    unsigned = bytes((int(message.type), 0, 0, 0, 0)) + body
    value = crc32_mpeg2(unsigned) if crc else CRC_SKIP
    return unsigned[:1] + value.to_bytes(4, "little") + body


def crc_field(frame: bytes) -> int:
    """The crc the frame carries."""
    return int.from_bytes(frame[1:5], "little")


def crc_ok(frame: bytes) -> bool:
    """True if the frame's crc field matches its contents."""
    return len(frame) == FRAME_SIZE and crc_matches(frame)


def decode(frame: bytes | bytearray | memoryview, *, verify_crc: bool = True) -> Message:
    """Decode one 41-byte frame into its message; ProtocolError subclasses on bad frames."""
    if len(frame) != FRAME_SIZE:
        raise FrameLengthError(f"a frame is {FRAME_SIZE} bytes, got {len(frame)}")
    frame = bytes(frame)
    if verify_crc and not crc_matches(frame):
        raise CrcError(crc_field(frame), frame_crc(frame))
    kind = _TYPE_BY_ID.get(frame[0])
    if kind is None:
        raise UnknownTypeError(frame[0])
    if kind in _RESPONSE_TYPES:
        return _decode_response(kind, frame)
    return decode_body(kind, frame[HEADER_SIZE:])


def _decode_response(kind: MessageType, frame: bytes) -> Response:
    """The Response (or None_) a whole frame carries; the hot path of the host."""
    values = _RESPONSE_BODY.unpack_from(frame, HEADER_SIZE)
    floats = values[2] + values[3] + values[4] + values[5] + values[6] + values[7]
    if floats != floats:  # a NaN (or inf − inf): keep NaN payloads bit for bit
        values = _unpack_body(kind, frame[HEADER_SIZE:])
    code = values[9]
    ticks_left, ticks_right, px, py, ox, oy, v_lin, v_ang, delta = values[:9]
    return Response(ticks_left, ticks_right, px, py, ox, oy, v_lin, v_ang, delta,
                    _RESULT_BY_CODE.get(code, code), kind)


def _unpack_body(kind: MessageType, body: bytes) -> tuple[Any, ...]:
    """The body fields of kind in wire order, float32 NaNs kept bit for bit."""
    values = _BODY_FORMATS[kind].unpack_from(body)
    nans = [(i, at) for i, at in _FLOAT_FIELDS[kind] if math.isnan(values[i])]
    if not nans:
        return values
    fixed = list(values)
    for index, offset in nans:
        fixed[index] = float32_nan_from_bits(int.from_bytes(body[offset : offset + 4], "little"))
    return tuple(fixed)


def decode_body(kind: MessageType, body: bytes) -> Message:
    """Build the message of type kind from its 36-byte body."""
    if kind in _EMPTY:
        return _EMPTY[kind]()
    values = _unpack_body(kind, body)
    if kind is MessageType.Config_Robot:
        return ConfigRobot(*values)
    if kind is MessageType.Config_PID:
        left, right, cross = (PidConstants(*values[i : i + 3]) for i in (0, 3, 6))
        return ConfigPid(left, right, cross)
    if kind is MessageType.Config_LED:
        return ConfigLed(*values)
    if kind is MessageType.Run_SetVelocity:
        return RunSetVelocity(*values)
    code = values[9]
    result: Result | int = _RESULT_BY_CODE.get(code, code)
    ticks_left, ticks_right, px, py, ox, oy, v_lin, v_ang, delta = values[:9]
    return Response(ticks_left, ticks_right, px, py, ox, oy, v_lin, v_ang, delta, result, kind)


def all_finite(message: Message) -> bool:
    """True if every float field of message is finite (no NaN or infinity)."""
    return all(
        math.isfinite(value) for value in _body_values(message) if isinstance(value, float)
    )
