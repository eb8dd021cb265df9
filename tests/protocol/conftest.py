"""Shared fixtures for the protocol tests: sample frames and the three ways of feeding a reader."""

from __future__ import annotations

from collections.abc import Callable

import pytest

from protocol import FrameReader, Message, MessageType, Response, Result, encode

Feeder = Callable[[FrameReader, bytes], list[Message]]


def feed_whole(reader: FrameReader, stream: bytes) -> list[Message]:
    """Feed the stream in one call."""
    return reader.feed(stream)


def feed_halves(reader: FrameReader, stream: bytes) -> list[Message]:
    """Feed the stream in two calls, split in the middle."""
    half = len(stream) // 2
    return reader.feed(stream[:half]) + reader.feed(stream[half:])


def feed_bytewise(reader: FrameReader, stream: bytes) -> list[Message]:
    """Feed the stream one byte per call."""
    out: list[Message] = []
    for i in range(len(stream)):
        out += reader.feed(stream[i : i + 1])
    return out


FEEDERS: dict[str, Feeder] = {"whole": feed_whole, "halves": feed_halves, "bytewise": feed_bytewise}


@pytest.fixture(params=list(FEEDERS), ids=list(FEEDERS))
def feeder(request: pytest.FixtureRequest) -> Feeder:
    """Each of the three feeding modes in turn: whole, in halves, one byte at a time."""
    return FEEDERS[request.param]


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


@pytest.fixture
def responses() -> list[Response]:
    """Three distinct status Responses A, B, C and a UART-error frame D of type None_."""
    uart_error = Response(result=Result.Error_UART_Overrun, type=MessageType.None_)
    return [status(0), status(1), status(2), uart_error]


@pytest.fixture
def frames(responses: list[Response]) -> list[bytes]:
    """The encoded frames of `responses`."""
    return [encode(r) for r in responses]
