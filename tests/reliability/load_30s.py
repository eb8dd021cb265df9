"""The full load run (not a test): 20 odometry viewers + 50 REST clients for 30 s on the demo.

    .venv/bin/python -m tests.reliability.load_30s [--seconds 30] [--no-viser]
"""

from __future__ import annotations

import argparse

from tests.browser.browser_support import demo_server
from tests.reliability.load import LoadResult, run_load


def demo_load(seconds: float, *extra: str) -> tuple[float, LoadResult]:
    """Unloaded odometry rate, then the load, against a fresh `p3dx-web --demo` in Run."""
    with demo_server(*extra) as server:
        assert server.post("/api/mode", {"mode": "run"}).status_code == 200
        unloaded = run_load(server.base_url, seconds=2.0, viewers=1, rest_clients=0)
        return unloaded.odometry_hz, run_load(server.base_url, seconds=seconds)


def main() -> None:
    """Run it and print the figures."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seconds", type=float, default=30.0)
    parser.add_argument("--no-viser", action="store_true")
    args = parser.parse_args()
    unloaded, result = demo_load(args.seconds, *(["--no-viser"] if args.no_viser else []))
    print(f"odometry unloaded: {unloaded:.1f} Hz")
    print(result.summary())


if __name__ == "__main__":
    main()
