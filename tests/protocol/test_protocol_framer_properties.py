"""FrameReader properties: soup never raises or yields a bad frame; chunking changes nothing."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from protocol import FrameReader, Message, MessageType, crc_ok, encode
from tests.protocol.protocol_strategies import ALL_MESSAGES, responses

PROPERTY = settings(deadline=None, max_examples=200)
SOUP = st.binary(max_size=600)
CHUNK_SIZES = st.lists(st.integers(1, 90), max_size=40)


def feed_in_chunks(reader: FrameReader, stream: bytes, sizes: list[int]) -> list[Message]:
    """Feed stream in chunks of the given sizes (the rest in one last chunk)."""
    out: list[Message] = []
    pos = 0
    for size in sizes:
        out += reader.feed(stream[pos : pos + size])
        pos += size
    return out + reader.feed(stream[pos:])


def assert_every_yield_verifies(reader: FrameReader, stream: bytes, out: list[Message]) -> None:
    """Each yielded message re-encodes to a verifying frame that really is in the stream."""
    for message in out:
        assert message.type in (MessageType.Response, MessageType.None_)
        frame = encode(message)
        assert crc_ok(frame)
        assert frame in stream
    assert reader.frames == len(out)
    consumed = reader.frames * 41 - reader.shared_bytes + reader.bytes_discarded + reader.pending
    assert consumed == len(stream)
    assert reader.pending < 41


@given(SOUP, CHUNK_SIZES)
@PROPERTY
def test_byte_soup_never_raises_nor_yields_a_bad_frame(soup: bytes, sizes: list[int]) -> None:
    """Arbitrary bytes in arbitrary chunks: no exception, and nothing yielded fails its CRC."""
    reader = FrameReader()
    out = feed_in_chunks(reader, soup, sizes)
    assert_every_yield_verifies(reader, soup, out)


@given(st.lists(st.one_of(SOUP.map(lambda b: b[:60]), ALL_MESSAGES), max_size=12), CHUNK_SIZES)
@PROPERTY
def test_frames_buried_in_soup_are_all_found(
    parts: list[bytes | Message], sizes: list[int]
) -> None:
    """Response frames between runs of garbage (and host frames) all come out, in order."""
    stream = b"".join(p if isinstance(p, bytes) else encode(p) for p in parts)
    expected = [
        p
        for p in parts
        if not isinstance(p, bytes) and p.type in (MessageType.Response, MessageType.None_)
    ]
    reader = FrameReader()
    out = feed_in_chunks(reader, stream, sizes)
    assert_every_yield_verifies(reader, stream, out)
    assert [encode(m) for m in out] == [encode(m) for m in expected]


@given(
    st.lists(st.one_of(SOUP.map(lambda b: b[:50]), responses(), responses(MessageType.None_))),
    CHUNK_SIZES,
)
@PROPERTY
def test_chunking_changes_nothing(parts: list[bytes | Message], sizes: list[int]) -> None:
    """Fed whole or in any chunks, a stream gives the same messages and the same counters."""
    stream = b"".join(p if isinstance(p, bytes) else encode(p) for p in parts)
    whole, chunked = FrameReader(), FrameReader()
    expected = [encode(m) for m in whole.feed(stream)]
    assert [encode(m) for m in feed_in_chunks(chunked, stream, sizes)] == expected
    counters = ("frames", "crc_errors", "resyncs", "bytes_discarded", "shared_bytes", "pending")
    assert [getattr(chunked, c) for c in counters] == [getattr(whole, c) for c in counters]
