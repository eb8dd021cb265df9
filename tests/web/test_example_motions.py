"""`examples/02_motions.py` against `p3dx-web --demo` as a real process: square and path close."""

from __future__ import annotations

import math
import re
import subprocess
import sys

import httpx
import pytest

from tests.web.test_demo import ROOT, demo  # noqa: F401  (the demo process fixture)

EXAMPLE = ROOT / "examples" / "02_motions.py"
pytestmark = pytest.mark.slow
ERRORS = re.compile(r"square closed: error by the estimate +([0-9.]+) cm, +[-+0-9.]+°; "
                    r"against the ground truth +([0-9.]+) cm")


def test_the_motions_example_closes_its_square_and_path(demo: tuple[str, object]) -> None:  # noqa: F811
    url, _ = demo
    before = httpx.get(url + "api/state").json()["truth"]
    run = subprocess.run([sys.executable, str(EXAMPLE), "--url", url.rstrip("/"), "--side", "0.4"],
                         capture_output=True, text=True, timeout=150, cwd=ROOT)
    assert run.returncode == 0, run.stdout + run.stderr
    match = ERRORS.search(run.stdout)
    assert match, run.stdout
    by_estimate, by_truth = (float(v) for v in match.groups())
    assert by_estimate < 1.0 and by_truth < 1.0  # cm: the timed example 01 closes to ~4 cm
    assert "path end:" in run.stdout and "closest to each waypoint" in run.stdout
    after = httpx.get(url + "api/state").json()["truth"]
    assert math.hypot(after["x"] - before["x"], after["y"] - before["y"]) < 0.02  # path ends home
