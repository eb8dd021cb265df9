"""protocol.batch: numpy's view of an aligned Response stream agrees with decode frame by frame."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from protocol import MessageType, Response, crc_field, decode, encode
from protocol.batch import RESPONSE_DTYPE, decode_responses
from tests.protocol.protocol_strategies import responses

FLOATS = (
    "position_x",
    "position_y",
    "orientation_x",
    "orientation_y",
    "velocity_linear",
    "velocity_angular",
)
INTS = ("ticks_left", "ticks_right", "delta_millis", "result")


@given(st.lists(st.one_of(responses(), responses(MessageType.None_)), max_size=30))
@settings(deadline=None, max_examples=100)
def test_batch_decoder_matches_per_frame_decode(messages: list[Response]) -> None:
    """Every field of every row equals what decode makes of that frame (floats bit for bit)."""
    frames = [encode(m) for m in messages]
    table = decode_responses(b"".join(frames))
    assert table.dtype == RESPONSE_DTYPE and table.shape == (len(frames),)
    for row, frame in zip(table, frames, strict=True):
        message = decode(frame)
        assert isinstance(message, Response)
        assert int(row["type"]) == int(message.type)
        assert int(row["crc"]) == crc_field(frame)
        for name in INTS:
            assert int(row[name]) == int(getattr(message, name)), name
        for name in FLOATS:
            assert row[name].tobytes() == struct.pack("<f", getattr(message, name)), name


def test_batch_decoder_reads_columns() -> None:
    """A column is one numpy array over the whole stream."""
    stream = b"".join(encode(Response(ticks_left=i, position_x=i / 2)) for i in range(10))
    table = decode_responses(stream)
    assert table["ticks_left"].tolist() == list(range(10))
    np.testing.assert_array_equal(table["position_x"], np.arange(10, dtype=np.float32) / 2)


@pytest.mark.parametrize("size", [1, 40, 42, 83])
def test_batch_decoder_refuses_a_partial_frame(size: int) -> None:
    """A stream that is not whole frames is refused with ValueError naming its length."""
    with pytest.raises(ValueError, match=str(size)):
        decode_responses(bytes(size))


def test_batch_decoder_accepts_an_empty_stream() -> None:
    """No bytes, no rows."""
    assert decode_responses(b"").shape == (0,)
