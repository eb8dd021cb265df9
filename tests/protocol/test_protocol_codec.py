"""encode/decode: frame size, the error tree, refusing values that do not fit, round trips."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from protocol import (
    ConfigLed,
    ConfigPid,
    ConfigRobot,
    CrcError,
    FrameLengthError,
    Message,
    MessageType,
    PidConstants,
    ProtocolError,
    Response,
    Result,
    RunGetStatus,
    RunSetVelocity,
    UnknownTypeError,
    all_finite,
    crc_ok,
    decode,
    encode,
)
from tests.protocol.protocol_strategies import (
    ALL_MESSAGES,
    MESSAGES_BY_TYPE,
    canonical_frames,
    seal,
)

PROPERTY = settings(deadline=None, max_examples=150)


@given(ALL_MESSAGES)
@PROPERTY
def test_every_message_encodes_to_41_bytes_with_its_type_byte(message: Message) -> None:
    """41 bytes, the type id first, a CRC that verifies."""
    frame = encode(message)
    assert len(frame) == 41
    assert frame[0] == int(message.type)
    assert crc_ok(frame)


@pytest.mark.parametrize("size", [0, 1, 40, 42, 82])
def test_decode_refuses_a_wrong_length(size: int) -> None:
    """A frame that is not 41 bytes raises FrameLengthError, a ProtocolError."""
    with pytest.raises(FrameLengthError, match="41 bytes"):
        decode(bytes(size))
    assert issubclass(FrameLengthError, ProtocolError)


def test_decode_refuses_a_bad_crc_and_says_both_values() -> None:
    """One flipped bit: CrcError carrying the received and the computed CRC."""
    frame = bytearray(encode(RunSetVelocity(0.5, 0.25)))
    frame[7] ^= 0x10
    with pytest.raises(CrcError) as caught:
        decode(bytes(frame))
    assert caught.value.received == 0x4D3617E1
    assert caught.value.computed != caught.value.received
    assert isinstance(caught.value, ProtocolError)


def test_decode_refuses_the_skip_crc_unless_told_not_to_verify() -> None:
    """0xFFFFFFFF is a skip request to the firmware, not a valid CRC for a host."""
    frame = encode(RunSetVelocity(0.5, 0.25), crc=False)
    with pytest.raises(CrcError):
        decode(frame)
    assert decode(frame, verify_crc=False) == RunSetVelocity(0.5, 0.25)


@pytest.mark.parametrize("type_id", [11, 12, 128, 255])
def test_decode_refuses_an_unknown_type(type_id: int) -> None:
    """Types 11 and up are no message: UnknownTypeError naming the id, with or without CRC check."""
    frame = seal(type_id, b"")
    for verify in (True, False):
        with pytest.raises(UnknownTypeError) as caught:
            decode(frame, verify_crc=verify)
        assert caught.value.type_id == type_id
        assert isinstance(caught.value, ProtocolError)


def test_crc_is_checked_before_the_type() -> None:
    """A damaged frame is reported as damaged, whatever its type byte says."""
    frame = bytearray(seal(200, b""))
    frame[1] ^= 1
    with pytest.raises(CrcError):
        decode(bytes(frame))


def test_type_zero_frame_decodes_as_a_response_of_type_none() -> None:
    """The firmware's UART-error answer: type 0, result carrying the UART error code."""
    frame = seal(0, bytes(34) + bytes([Result.Error_UART_Parity]))
    message = decode(frame)
    assert isinstance(message, Response)
    assert message.type is MessageType.None_
    assert message.result is Result.Error_UART_Parity
    assert encode(message) == frame


def test_unknown_result_byte_is_kept_as_an_int() -> None:
    """A result the table does not name survives decoding as its number."""
    message = decode(seal(1, bytes(34) + bytes([200])))
    assert isinstance(message, Response)
    assert message.result == 200 and not isinstance(message.result, Result)


def test_memoryview_and_bytearray_frames_decode() -> None:
    """decode takes any bytes-like frame."""
    frame = encode(RunSetVelocity(0.5, 0.25))
    assert decode(bytearray(frame)) == decode(memoryview(frame)) == RunSetVelocity(0.5, 0.25)


@pytest.mark.parametrize(
    "message",
    [
        pytest.param(ConfigRobot(0.3, 0.5, 0.5, -1, 500), id="negative_ticks_left"),
        pytest.param(ConfigRobot(0.3, 0.5, 0.5, 500, 2**32), id="ticks_right_over_u32"),
        pytest.param(ConfigRobot(1e39, 0.5, 0.5, 500, 500), id="baseline_f32_overflow"),
        pytest.param(RunSetVelocity(3.5e38, 0.0), id="linear_f32_overflow"),
        pytest.param(RunSetVelocity(0.0, -1e300), id="angular_f32_overflow"),
        pytest.param(ConfigLed(12.0, 11.0, 0.2, -5), id="negative_led_period"),
        pytest.param(
            ConfigPid(PidConstants(1.0, 0.0, 0.0), PidConstants(1e40, 0, 0), PidConstants(0, 0, 0)),
            id="pid_f32_overflow",
        ),
        pytest.param(Response(ticks_left=2**31), id="ticks_over_i32"),
        pytest.param(Response(delta_millis=65536), id="delta_millis_over_u16"),
        pytest.param(Response(delta_millis=-1), id="negative_delta_millis"),
        pytest.param(Response(result=256), id="result_over_u8"),
        pytest.param(Response(type=MessageType.Run_GetStatus), id="response_with_request_type"),
    ],
)
def test_encode_refuses_values_that_do_not_fit(message: Message) -> None:
    """ValueError naming the message, before any byte is produced."""
    with pytest.raises(ValueError, match=type(message).__name__):
        encode(message)


def test_f32_edge_values_are_accepted() -> None:
    """The largest float32 and infinities fit the wire; NaN passes encode but fails all_finite."""
    biggest = 3.4028234663852886e38
    assert decode(encode(RunSetVelocity(biggest, -math.inf))) == RunSetVelocity(biggest, -math.inf)
    nan_message = RunSetVelocity(math.nan, 0.0)
    assert math.isnan(decode(encode(nan_message)).linear)  # type: ignore[union-attr]
    assert not all_finite(nan_message)
    assert all_finite(RunSetVelocity(0.5, 0.25))


def test_empty_requests_have_zero_bodies() -> None:
    """Requests without a body send 36 zero bytes."""
    assert encode(RunGetStatus())[5:] == bytes(36)


@pytest.mark.parametrize("kind", list(MessageType), ids=lambda k: k.name)
@given(data=st.data())
@PROPERTY
def test_decode_inverts_encode_for_every_type(kind: MessageType, data: st.DataObject) -> None:
    """decode(encode(m)) == m for every float32-representable value, and the type survives."""
    message = data.draw(MESSAGES_BY_TYPE[kind])
    decoded = decode(encode(message))
    assert decoded == message
    assert decoded.type is kind


@given(ALL_MESSAGES)
@PROPERTY
def test_encode_inverts_decode_on_every_encoded_frame(message: Message) -> None:
    """encode(decode(f)) == f byte for byte for every frame encode produces."""
    frame = encode(message)
    assert encode(decode(frame)) == frame


@given(canonical_frames())
@PROPERTY
def test_encode_inverts_decode_on_every_canonical_frame(frame: bytes) -> None:
    """Any spec-valid frame (any used-body bytes, NaN payloads included) re-encodes identically."""
    assert encode(decode(frame)) == frame


@pytest.mark.parametrize(
    "word",
    ["0100807f", "ffffbfff", "0000c07f", "0100c0ff", "0000807f"],
    ids=["signalling_nan", "negative_signalling_nan", "quiet_nan", "quiet_nan_payload", "inf"],
)
def test_float32_specials_survive_decode_and_encode_bit_for_bit(word: str) -> None:
    """NaN payloads, signalling NaNs included, and infinities come back with the same bytes."""
    frame = seal(int(MessageType.Run_SetVelocity), bytes.fromhex(word) * 2)
    message = decode(frame)
    assert isinstance(message, RunSetVelocity)
    assert encode(message) == frame
    assert not all_finite(message)
