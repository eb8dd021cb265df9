"""Key, joystick and e-stop inputs → wire with the 3D scene open, at the default 50 Hz poll.

`bench.browser_latency`'s rig and driver (the real page in software-rendered Chromium, the
scene's iframe loaded and drawing, a wire tap on the demo's serial writes), 50 rounds of every
input kind at the default poll rate only, as ratios to one exchange (7.12 ms); the target is
one exchange + 5 ms (1.70 exchanges) at p99. The demo's board runs in its own process.
"""

from __future__ import annotations

from .browser_latency import EXCHANGE_MS, kind_rows, measure
from .common import Row


def run(quick: bool = False) -> list[Row]:
    """50 rounds (3 in quick) of every kind at 50 Hz with the scene open."""
    tally, extra = measure(50.0, 3 if quick else 50, seed=0)
    rows = [Row("one exchange at 115200 baud (2 × 41 bytes)", EXCHANGE_MS, "ms",
                "the ratios' unit")]
    for kind, samples in tally.samples.items():
        rows += kind_rows("@ 50 Hz, scene open", kind, samples)
    return rows + extra
