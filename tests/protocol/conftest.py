"""Shared fixtures for the protocol tests: the three ways of feeding a FrameReader."""

from __future__ import annotations

from collections.abc import Callable

import pytest

from protocol import FrameReader, Message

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
