"""A recording's wire frames as numpy columns, through `protocol.batch` (for analysis).

    from p3dx_web.recording.batch import wire_columns
    stamps, frames = wire_columns("p3dx-20261216T190000.000Z.mcap")
    frames["position_x"], frames["ticks_left"], frames["delta_millis"]  # one row per frame
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from p3dx_web.recording.channels import WIRE
from p3dx_web.recording.files import read_until_cut
from protocol import FRAME_SIZE
from protocol.batch import decode_responses


def wire_columns(path: str | Path, direction: str = "rx") -> tuple[np.ndarray, np.ndarray]:
    """(log times in s, structured array) of the whole, CRC-good frames read from the robot
    (tx: as sent); damaged chunks and fillers are left out. Reads cut-short files too."""
    stamps: list[float] = []
    chunks: list[bytes] = []
    with Path(path).open("rb") as stream:
        for _topic, log_time, data in read_until_cut(stream, [WIRE]):
            frame = json.loads(data)
            raw = bytes.fromhex(frame["data"])
            if frame["direction"] == direction and frame["ok"] and len(raw) == FRAME_SIZE:
                stamps.append(log_time / 1e9)
                chunks.append(raw)
    return np.array(stamps), decode_responses(b"".join(chunks))
