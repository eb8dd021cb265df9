"""Profile the link thread (cProfile): what bounds the link ratios; `python -m bench.profile_link`.

Writes bench/PROFILE.md: per exchange, the link thread's time waiting in select, in the
write and ioctl syscalls, and in Python, plus the top entries by own time, unpaced and paced.
"""

from __future__ import annotations

import cProfile
import io
import pstats
import site
import sys
from pathlib import Path
from typing import Any

from emulator.transport import serve_pty
from p3dx_web.link import robot_link as link_module

from .link import BAUD, _board, bare_loop_rate, link_poll_rate

PROFILE = Path(__file__).with_name("PROFILE.md")
REPO_ROOT = Path(__file__).resolve().parent.parent
WAITS = {"<built-in method time.sleep>", "<method 'acquire' of '_thread.lock' objects>"}
"""Sleeps and lock waits (link start-up, idle condition waits): not part of an exchange."""
SYSCALLS = {"select": "<built-in method select.select>",
            "poll (fastport)": "<method 'poll' of 'select.poll' objects>",
            "write": "<built-in method posix.write>",
            "ioctl (in_waiting)": "<built-in method fcntl.ioctl>"}


def profiled_link(baud: int | None, seconds: float) -> tuple[float, float, cProfile.Profile]:
    """(bare loop exchanges/s, link exchanges/s, the link thread's profile)."""
    profile = cProfile.Profile()
    original = link_module.RobotLink._run

    def run(self: link_module.RobotLink) -> None:
        profile.enable()
        try:
            original(self)
        finally:
            profile.disable()

    link_module.RobotLink._run = run  # type: ignore[method-assign]
    try:
        with serve_pty(_board(), baud=baud) as handle:
            bare = bare_loop_rate(handle.url, seconds / 2)
            rate, _, _ = link_poll_rate(handle.url, seconds)
    finally:
        link_module.RobotLink._run = original  # type: ignore[method-assign]
    return bare, rate, profile


def section(title: str, bare: float, rate: float, profile: cProfile.Profile) -> list[str]:
    """Markdown for one profile."""
    out = io.StringIO()
    stats = pstats.Stats(profile, stream=out)
    table: dict[tuple[str, int, str], tuple[int, int, float, float, Any]] = stats.stats  # type: ignore[attr-defined]
    calls = {name: value for (_, _, name), value in table.items()}
    exchanges = max(1, calls.get("transact", (1,))[0])
    waits = sum(value[2] for name, value in calls.items() if name in WAITS)
    total = stats.total_tt - waits  # type: ignore[attr-defined]
    lines = [f"## {title}", "",
             f"bare loop {bare:.0f}/s, RobotLink {rate:.0f}/s (ratio {rate / bare:.2f}); "
             f"link thread per exchange (cProfile inflates Python time):", ""]
    spent = 0.0
    for label, key in SYSCALLS.items():
        seconds = calls[key][2] if key in calls else 0.0
        spent += seconds
        lines.append(f"- {label}: {seconds / exchanges * 1e6:.0f} µs")
    lines += [f"- Python (framer, codec, pyserial, queueing): "
              f"{(total - spent) / exchanges * 1e6:.0f} µs", "", "```"]
    stats.sort_stats("tottime").print_stats(12)
    lines += [_relative(line) for line in out.getvalue().splitlines()
              if line.strip() and not line.startswith(("   Ordered", "   List"))]
    return [*lines, "```", ""]


def _relative(line: str) -> str:
    """A profile line with this machine's paths cut to package-relative ones."""
    for prefix in sorted({*site.getsitepackages(), str(REPO_ROOT)}, key=len, reverse=True):
        line = line.replace(prefix.rstrip("/") + "/", "")
    return line


def main() -> int:
    """Profile unpaced and paced; write PROFILE.md."""
    lines = ["# Link profile", "", "Produced by `python -m bench.profile_link`.", ""]
    for title, baud in (("unpaced pty", None), (f"paced {BAUD} baud", BAUD)):
        lines += section(title, *profiled_link(baud, 4.0))
    PROFILE.write_text("\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
