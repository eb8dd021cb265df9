"""Recover a cut-short recording: `python -m p3dx_web.recording.recover IN.mcap OUT.mcap`.

A file killed mid-write (SIGKILL, power loss, disk full) has no summary, so seeking readers
and `--replay` refuse it; `mcap`'s non-seeking reader still reads it up to the cut. This
copies every readable schema, channel, message and metadata record into a complete file.
"""

from __future__ import annotations

import sys
from pathlib import Path

from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader
from mcap.writer import CompressionType, Writer

from p3dx_web.recording.writer import CHUNK_SIZE, PROFILE


def recover(source: Path, target: Path) -> int:
    """Copy what is readable from source into a finished target; the number of messages."""
    count = 0
    with source.open("rb") as inp, target.open("xb") as out:
        writer = Writer(out, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD)
        writer.start(profile=PROFILE, library="p3dx-web recover")
        schemas: dict[int, int] = {}
        channels: dict[int, int] = {}
        reader = NonSeekingReader(inp)
        try:
            for metadata in reader.iter_metadata():
                writer.add_metadata(metadata.name, dict(metadata.metadata))
        except (McapError, ValueError, EOFError, AssertionError):
            pass
        inp.seek(0)
        try:
            for schema, channel, message in NonSeekingReader(inp).iter_messages(
                    log_time_order=False):
                if channel.id not in channels:
                    schema_id = 0
                    if schema is not None:
                        if schema.id not in schemas:
                            schemas[schema.id] = writer.register_schema(
                                schema.name, schema.encoding, schema.data)
                        schema_id = schemas[schema.id]
                    channels[channel.id] = writer.register_channel(
                        channel.topic, channel.message_encoding, schema_id,
                        dict(channel.metadata))
                writer.add_message(channels[channel.id], message.log_time, message.data,
                                   message.publish_time, message.sequence)
                count += 1
        except (McapError, ValueError, EOFError, AssertionError):
            pass  # the cut
        writer.finish()
    return count


def main(argv: list[str] | None = None) -> int:
    """CLI: exit 2 on bad arguments or an unreadable source."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 2:
        print("usage: python -m p3dx_web.recording.recover IN.mcap OUT.mcap", file=sys.stderr)
        return 2
    try:
        count = recover(Path(args[0]), Path(args[1]))
    except OSError as exc:
        print(f"recover: {exc}", file=sys.stderr)
        return 2
    print(f"recover: {count} messages written to {args[1]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
