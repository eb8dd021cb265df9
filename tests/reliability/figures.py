"""The issue note's figures from one run (not a test): faults through the emulator, then load.

    .venv/bin/python -m tests.reliability.figures [--load-seconds 30]

Frames exchanged, faults injected, corrupted frames accepted (must be 0), recovery after a
misalignment (lost byte, stray byte) and after a replug, then REST p99 and odometry rate.
"""

from __future__ import annotations

import argparse

from emulator import Emulator, EmulatorConfig
from emulator.transport import serve_pty
from tests.reliability.faults import ProducedFrames, add_stray_byte, lose_one_byte
from tests.reliability.load_30s import demo_load
from tests.reliability.scenarios import damage_window, misalignment, to_run, unplug_replug
from tests.web.conftest import running_client, server_settings


def faults() -> None:
    """Line damage both ways, two misalignments, one replug; print what the server saw."""
    board = serve_pty(Emulator(EmulatorConfig(watchdog_ms=5000)), seed=11)
    try:
        produced = ProducedFrames(board)
        with running_client(server_settings(board)) as client:
            to_run(client)

            def set_rates(rate: float) -> None:
                board.set_faults(drop_rate=rate, corrupt_rate=rate)

            damage = damage_window(client, board, produced, set_rates, 0.002,
                                   lambda: board.to_board.dropped + board.to_host.dropped
                                   + board.to_board.corrupted + board.to_host.corrupted >= 60,
                                   timeout=120.0)
            lost = [misalignment(client, board, lose_one_byte) for _ in range(3)]
            stray = [misalignment(client, board, add_stray_byte) for _ in range(3)]
            replug = unplug_replug(client, board, reset=False, hold=1.0)
            link = client.get("/api/state").json()["link"]
    finally:
        board.close()
    injected = damage.injected + len(lost) + len(stray) + 1
    print(f"frames exchanged: {link['tx_frames']} sent, {link['rx_frames']} received "
          f"({produced.count} produced by the board)")
    print(f"faults injected: {damage.injected} damaged bytes (drop+corrupt, both ways), "
          f"{len(lost)} lost-byte and {len(stray)} stray-byte misalignments, 1 unplug "
          f"= {injected}")
    print(f"counted: crc_errors {link['crc_errors']}, timeouts {link['timeouts']}, resyncs "
          f"{link['resyncs']}, board_crc_errors {link['board_crc_errors']}, realigns "
          f"{link['realigns']}, fillers {link['fillers']}, stalls {link['stalls']}, "
          f"reconnects {link['reconnects']}")
    print(f"corrupted frames accepted: {damage.accepted_not_produced} answers, "
          f"{damage.poses_not_produced} odometry")
    for name, runs in (("lost byte", lost), ("stray byte", stray)):
        times = ", ".join(f"{r.seconds * 1000:.0f} ms/{r.fillers} fillers" for r in runs)
        print(f"recovery after misalignment ({name}): {times}")
    print(f"replug: down after {replug.down_after * 1000:.0f} ms, mode known "
          f"{replug.back_after * 1000:.0f} ms after replug ({replug.open_failures} reopen "
          f"attempts in {replug.unplugged_for:.1f} s unplugged)")


def main() -> None:
    """Faults, then the load."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--load-seconds", type=float, default=30.0)
    args = parser.parse_args()
    faults()
    unloaded, load = demo_load(args.load_seconds)
    print(f"load (demo with viser): odometry unloaded {unloaded:.1f} Hz; {load.summary()}")


if __name__ == "__main__":
    main()
