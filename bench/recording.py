"""Recording on vs off in the same run: paced link rate, teleop → wire p99, CPU, bytes/hour.

The real app under uvicorn in a thread, the emulator behind `serve_pty` at 115200 baud (the
latency bench's rig). Recording is switched on and off by the service the API uses, in
alternating turns, so load drift hits both alike. Exchanges/s are measured at the highest
poll rate (140 Hz, the link as busy as the baud allows); CPU is this whole process (server, link,
emulator thread) per second of wall time at the default 50 Hz poll.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

from mcap.reader import make_reader

from p3dx_web.recording import files

from .common import Row, percentile
from .latency import command_latencies, rig

DEFAULT_POLL_HZ = 50.0
BUSY_POLL_HZ = 140.0
"""The settings' highest poll rate: about what 115200 baud carries (140.5 exchanges/s)."""


def _switch(app: Any, directory: Path, on: bool) -> None:
    service = app.state.recording
    service.directory = directory
    if on:
        service.start()
    else:
        service.stop()
        for recorder in service._finishing:
            recorder.join(30)


def _rate(app: Any, seconds: float) -> float:
    stats = app.state.controller.link.stats
    rx0, t0 = stats.rx_frames, time.perf_counter()
    time.sleep(seconds)
    return (stats.rx_frames - rx0) / (time.perf_counter() - t0)


def _cpu(seconds: float) -> float:
    cpu0, t0 = time.process_time(), time.perf_counter()
    time.sleep(seconds)
    return (time.process_time() - cpu0) / (time.perf_counter() - t0)


def run(quick: bool = False) -> list[Row]:
    """Rows for bench/RESULTS.md; quick=True is a smoke run of a second or so per turn."""
    seconds, count, rounds = (1.0, 6, 1) if quick else (4.0, 60, 4)
    rate: dict[bool, list[float]] = {False: [], True: []}
    latency: dict[bool, list[float]] = {False: [], True: []}
    cpu: dict[bool, list[float]] = {False: [], True: []}
    dropped = 0
    failed = {False: 0, True: 0}
    with tempfile.TemporaryDirectory(prefix="p3dx-bench-rec-") as tmp:
        directory = Path(tmp)
        with rig(BUSY_POLL_HZ) as r:
            for _ in range(rounds):
                for on in (False, True):
                    _switch(r.app, directory, on)
                    rate[on].append(_rate(r.app, seconds))
                    try:
                        latency[on] += command_latencies(r, count)[1]
                    except RuntimeError:  # a frame lost on a very loaded machine: turn left out
                        failed[on] += 1
                    if on:
                        dropped += r.app.state.recording.recorder.dropped
                    _switch(r.app, directory, False)
        for path in files.recordings(directory):
            path.unlink()
        with rig(DEFAULT_POLL_HZ) as r:
            for _ in range(rounds):
                for on in (False, True):
                    _switch(r.app, directory, on)
                    cpu[on].append(_cpu(seconds))
                    _switch(r.app, directory, False)
            sizes, spans = 0, 0.0
            for path in files.recordings(directory):
                with path.open("rb") as stream:
                    summary = make_reader(stream).get_summary()
                assert summary is not None and summary.statistics is not None
                stats = summary.statistics
                sizes += path.stat().st_size
                spans += (stats.message_end_time - stats.message_start_time) / 1e9
    off_rate, on_rate = sum(rate[False]) / len(rate[False]), sum(rate[True]) / len(rate[True])
    off_p99, on_p99 = (percentile([v * 1e3 for v in latency[k]], 99) for k in (False, True))
    off_cpu, on_cpu = sum(cpu[False]) / len(cpu[False]), sum(cpu[True]) / len(cpu[True])
    return [
        Row("paced link, recording off", off_rate, "exchanges/s", "poll 140 Hz (the baud's limit)"),
        Row("paced link, recording on", on_rate, "exchanges/s",
            f"recorder queue drops {dropped}"),
        Row("paced link: recording on / off", on_rate / off_rate, "ratio", "target ≥ 0.97"),
        Row("teleop → wire p99, recording off", off_p99, "ms",
            f"n={len(latency[False])}, turns lost {failed[False]}"),
        Row("teleop → wire p99, recording on", on_p99, "ms",
            f"n={len(latency[True])}, turns lost {failed[True]}"),
        Row("teleop → wire p99: off / on", off_p99 / on_p99, "ratio",
            "target ≥ 0.97 (lower latency is better, so off/on)"),
        Row("server CPU at poll 50 Hz, recording off", off_cpu, "cores",
            "server + link + emulator thread"),
        Row("server CPU at poll 50 Hz, recording on", on_cpu, "cores", ""),
        Row("recording size at poll 50 Hz, idle in Run", sizes / spans * 3600 / 2**20,
            "MiB/hour", "zstd chunks of 16 KiB, every channel"),
    ]
