"""Run every benchmark and write bench/RESULTS.md: `python -m bench [--quick] [--only NAME]`."""

from __future__ import annotations

import argparse
import datetime
import importlib
import os
import platform
import re
import sys
import time
from pathlib import Path

from .common import Row

BENCHMARKS = ["codec", "link", "latency", "browser_latency", "scene_latency", "page_cpu",
              "critical_path", "fanout", "footprint",
              "emulator", "recording", "foxglove", "odometry", "motion", "calibration",
              "ros2", "realign"]
RESULTS = Path(__file__).with_name("RESULTS.md")
TARGET = re.compile(r"target ([≥≤]) ([0-9.]+)")


def describe_machine() -> str:
    """One line naming the CPU, cores, memory and Python."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    mem = ""
    try:
        kib = int(Path("/proc/meminfo").read_text().split()[1])
        mem = f", {kib / 2**20:.0f} GiB"
    except (OSError, ValueError, IndexError):
        pass
    return (f"{cpu}, {os.cpu_count()} cores{mem}, {platform.system()} {platform.release()}, "
            f"Python {platform.python_version()}")


def render(sections: dict[str, list[Row]], command: str, seconds: float,
           load: tuple[float, float] | None = None) -> str:
    """RESULTS.md text; load is the 1-minute load average at the start and the end."""
    lines = [
        "# Benchmark results",
        "",
        f"- command: `{command}`",
        f"- date: {datetime.date.today().isoformat()}, took {seconds:.0f} s",
        f"- machine: {describe_machine()} (shared and noisy: read the ratios, not the absolutes)",
    ]
    if load is not None:
        lines.append(f"- load average (1 min) at start / end: {load[0]:.2f} / {load[1]:.2f} "
                     "(other work on the machine)")
    lines.append("")
    for name, rows in sections.items():
        lines += [f"## {name}", "", "| what | value | unit | note |", "|---|---:|---|---|"]
        lines += [f"| {r.name} | {r.value:.4g} | {r.unit} | {r.note} |" for r in rows]
        lines.append("")
    return "\n".join(lines + targets(sections))


def targets(sections: dict[str, list[Row]]) -> list[str]:
    """A "Targets" section: every row whose note reads "target ≥ X" (or ≤ X), met or missed."""
    found = []
    for name, rows in sections.items():
        for row in rows:
            match = TARGET.search(row.note)
            if match:
                sign, goal = match.groups()
                ok = row.value >= float(goal) if sign == "≥" else row.value <= float(goal)
                met = "met" if ok else "**missed**"
                found.append(f"| {name}: {row.name} | {row.value:.3f} | {sign} {goal} | {met} |")
    if not found:
        return []
    return ["## Targets", "", "What limits a missed one: `bench/PROFILE.md` "
            "(`python -m bench.profile_link`).", "", "| figure | value | target | |",
            "|---|---:|---:|---|", *found, ""]


def main(argv: list[str] | None = None) -> int:
    """Entry point."""
    parser = argparse.ArgumentParser(prog="python -m bench", description=__doc__)
    parser.add_argument("--quick", action="store_true", help="smoke mode: a second or two each")
    parser.add_argument("--only", action="append", choices=BENCHMARKS)
    parser.add_argument("--no-write", action="store_true", help="print only")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    load_start = os.getloadavg()[0]
    sections: dict[str, list[Row]] = {}
    for name in args.only or BENCHMARKS:
        try:
            module = importlib.import_module(f"bench.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"bench.{name}":
                raise
            print(f"bench: {name}: not written yet", file=sys.stderr)
            continue
        print(f"bench: {name} ...", file=sys.stderr, flush=True)
        sections[name] = module.run(quick=args.quick)
        for row in sections[name]:
            print(f"  {row.name}: {row.value:.4g} {row.unit} {row.note}", file=sys.stderr)
    text = render(sections, " ".join(["python -m bench", *(argv or sys.argv[1:])]),
                  time.perf_counter() - start, (load_start, os.getloadavg()[0]))
    if not args.no_write and not args.quick:
        RESULTS.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
