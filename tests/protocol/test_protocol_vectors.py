"""The spec's known vectors and tables (protocol.md), checked against the implementation."""

from __future__ import annotations

import pytest

from protocol import (
    CRC_SKIP,
    FRAME_SIZE,
    MessageType,
    Response,
    Result,
    RunGetStatus,
    RunSetVelocity,
    crc32_mpeg2,
    crc_field,
    crc_ok,
    encode,
)
from protocol.crc import crc32_mpeg2_bitwise

SPEC_MESSAGE_TYPES = {
    0: "None",
    1: "Response",
    2: "ModeChange_Config",
    3: "ModeChange_Run",
    4: "Config_Robot",
    5: "Config_PID",
    6: "Config_LED",
    7: "Run_GetStatus",
    8: "Run_SetVelocity",
    9: "Emergency_Begin",
    10: "Emergency_End",
}
SPEC_RESULTS = {
    0: "Ok",
    1: "Error_InvalidArguments",
    2: "Error_Hal",
    3: "Error_FaultPinTriggered",
    4: "Error_UART_Crc",
    5: "Error_UART_NegativeTimeout",
    6: "Error_UART_ReceiveTimeoutElapsed",
    7: "Error_UART_Parity",
    8: "Error_UART_Frame",
    9: "Error_UART_Noise",
    10: "Error_UART_Overrun",
    11: "Error_Encoder_InvalidTimer",
    12: "Error_Encoder_NonPositiveTicksPerRevolution",
    13: "Error_Encoder_NonPositiveWheelCircumference",
    14: "Error_Encoder_GetTick",
    15: "Error_Buzzer_Timer",
    16: "Error_MessageHandler_InvalidState",
    17: "Error_MessageHandler_Config_NonPositiveBaseline",
    18: "Error_MessageHandler_Config_NonPositiveWheelCircumference",
    19: "Error_MessageHandler_Config_NonPositiveTicksPerRevolution",
    20: "Error_MessageHandler_Config_NonPositiveLEDUpdatePeriod",
    21: "Error_Command_NotRecognized",
    22: "Error_Command_NotAvailable",
}


def test_crc_check_value() -> None:
    """CRC-32/MPEG-2 of b"123456789" is the catalogue's check value."""
    assert crc32_mpeg2(b"123456789") == 0x0376E6E7
    assert crc32_mpeg2_bitwise(b"123456789") == 0x0376E6E7


def test_crc_of_empty_input_is_the_initial_value() -> None:
    """No input, no final XOR: the CRC is the init value 0xFFFFFFFF."""
    assert crc32_mpeg2(b"") == 0xFFFFFFFF


@pytest.mark.parametrize("size", [1, 2, 3, 4, 5, 41, 100])
def test_fast_crc_matches_the_bitwise_reference(size: int) -> None:
    """The zlib-based CRC equals the bit-by-bit definition."""
    data = bytes((i * 37 + 11) % 256 for i in range(size))
    assert crc32_mpeg2(data) == crc32_mpeg2_bitwise(data)


@pytest.mark.parametrize(
    ("message", "crc"),
    [
        pytest.param(RunGetStatus(), 0xE2C4FC74, id="run_get_status"),
        pytest.param(Response(), 0x6AAD16D4, id="response_ok"),
        pytest.param(RunSetVelocity(0.5, 0.25), 0x4D3617E1, id="set_velocity_0.5_0.25"),
    ],
)
def test_known_frame_crcs(message: RunGetStatus | Response | RunSetVelocity, crc: int) -> None:
    """The three frames of protocol.md's vector table carry the listed CRC, little-endian."""
    frame = encode(message)
    assert len(frame) == FRAME_SIZE == 41
    assert crc_field(frame) == crc
    assert frame[1:5] == crc.to_bytes(4, "little")
    assert crc_ok(frame)


def test_set_velocity_vector_layout() -> None:
    """Type byte, then linear and angular as little-endian float32 at body offsets 0 and 4."""
    frame = encode(RunSetVelocity(0.5, 0.25))
    assert frame[0] == 8
    assert frame[5:13] == bytes.fromhex("0000003f0000803e")
    assert frame[13:] == bytes(28)


def test_response_result_sits_at_frame_offset_39() -> None:
    """protocol.md: the result byte of a Response is at body offset 34, frame offset 39."""
    frame = encode(Response(result=Result.Error_Command_NotAvailable))
    assert frame[39] == 22
    assert frame[40] == 0


def test_crc_off_writes_the_skip_value() -> None:
    """crc=False writes 0xFFFFFFFF like the original ROS node, and changes nothing else."""
    plain, skipped = encode(RunSetVelocity(0.5, 0.25)), encode(RunSetVelocity(0.5, 0.25), crc=False)
    assert len(skipped) == 41
    assert skipped[1:5] == b"\xff\xff\xff\xff"
    assert crc_field(skipped) == CRC_SKIP == 0xFFFFFFFF
    assert skipped[:1] + skipped[5:] == plain[:1] + plain[5:]
    assert not crc_ok(skipped)


def test_message_type_ids_and_names_match_the_spec() -> None:
    """Every id of the spec's table, and nothing else; None is spelt None_ in Python."""
    assert {t.value: t.name for t in MessageType} == {
        i: ("None_" if name == "None" else name) for i, name in SPEC_MESSAGE_TYPES.items()
    }


def test_result_ids_and_names_match_the_spec() -> None:
    """Every result code of the spec's table with the firmware's name, and nothing else."""
    assert {r.value: r.name for r in Result} == SPEC_RESULTS
