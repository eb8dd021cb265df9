"""Hypothesis strategies for every protocol message, and for canonical frames built byte by byte."""

from __future__ import annotations

from hypothesis import strategies as st

from protocol import (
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
    crc32_mpeg2,
)

F32 = st.floats(width=32, allow_nan=False)
"""Every float32 value except NaN (NaN != NaN would defeat equality); infinities included."""
U32 = st.integers(0, 2**32 - 1)
I32 = st.integers(-(2**31), 2**31 - 1)
U16 = st.integers(0, 2**16 - 1)
RESULT_BYTE = st.one_of(st.sampled_from(list(Result)), st.integers(len(Result), 255))

PID = st.builds(PidConstants, F32, F32, F32)

MESSAGES_BY_TYPE: dict[MessageType, st.SearchStrategy[Message]] = {
    MessageType.ModeChange_Config: st.just(ModeChangeConfig()),
    MessageType.ModeChange_Run: st.just(ModeChangeRun()),
    MessageType.Config_Robot: st.builds(ConfigRobot, F32, F32, F32, U32, U32),
    MessageType.Config_PID: st.builds(ConfigPid, PID, PID, PID),
    MessageType.Config_LED: st.builds(ConfigLed, F32, F32, F32, U32),
    MessageType.Run_GetStatus: st.just(RunGetStatus()),
    MessageType.Run_SetVelocity: st.builds(RunSetVelocity, F32, F32),
    MessageType.Emergency_Begin: st.just(EmergencyBegin()),
    MessageType.Emergency_End: st.just(EmergencyEnd()),
}


def responses(kind: MessageType = MessageType.Response) -> st.SearchStrategy[Response]:
    """Responses of type kind (Response, or None_ after a UART error) with every field drawn."""
    return st.builds(
        Response, I32, I32, F32, F32, F32, F32, F32, F32, U16, RESULT_BYTE, st.just(kind)
    )


MESSAGES_BY_TYPE[MessageType.Response] = responses(MessageType.Response)
MESSAGES_BY_TYPE[MessageType.None_] = responses(MessageType.None_)
ALL_MESSAGES: st.SearchStrategy[Message] = st.one_of(*MESSAGES_BY_TYPE.values())

USED_BODY_BYTES = {
    MessageType.Config_Robot: 20,
    MessageType.Config_PID: 36,
    MessageType.Config_LED: 16,
    MessageType.Run_SetVelocity: 8,
    MessageType.Response: 35,
    MessageType.None_: 35,
}
"""Body bytes each type uses, from protocol.md's body table; the rest are zero."""


def seal(type_id: int, body: bytes) -> bytes:
    """A 41-byte frame of type_id and body (padded with zeros) carrying its correct CRC."""
    body = body + bytes(36 - len(body))
    crc = crc32_mpeg2(bytes((type_id, 0, 0, 0, 0)) + body)
    return bytes((type_id,)) + crc.to_bytes(4, "little") + body


@st.composite
def canonical_frames(draw: st.DrawFn) -> bytes:
    """Any frame the spec allows: known type, any used-body bytes, zeros after, a real CRC."""
    kind = draw(st.sampled_from(list(MessageType)))
    used = draw(
        st.binary(min_size=USED_BODY_BYTES.get(kind, 0), max_size=USED_BODY_BYTES.get(kind, 0))
    )
    return seal(int(kind), used)


def status(n: int) -> Response:
    """A distinct full status Response (every field non-zero), numbered n."""
    return Response(
        ticks_left=100 + n,
        ticks_right=-200 - n,
        position_x=1.5 + n,
        position_y=-0.25 * n,
        orientation_x=0.5,
        orientation_y=-0.75,
        velocity_linear=0.125,
        velocity_angular=-1.0,
        delta_millis=10 + n,
        result=Result.Ok,
    )
