"""The host's pose through the wire: the server against the emulator over a real pty.

The emulator's physics is the ground truth; the board's own pose (`"firmware"`) is shown to
miss slow turns, the host's to follow them.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from emulator import Emulator, EmulatorConfig
from emulator.transport import EmulatorHandle, serve_pty
from p3dx_web.core.settings import Settings
from p3dx_web.odometry.host import repeats_counts
from tests.waiting import OdometryCollector
from tests.web.conftest import controller_of, running_client, server_settings, wait_for

FIXED = {"firmware": "fixed"}  # Run → Config works on a fixed board (stock: it cannot leave Run)


def emulator_config(**values: Any) -> EmulatorConfig:
    """The emulator's config, keeping only fields this emulator has."""
    known = {f.name for f in dataclasses.fields(EmulatorConfig)}
    return EmulatorConfig(watchdog_ms=1000, **{k: v for k, v in values.items() if k in known})


def settings_for(board: EmulatorHandle, **values: Any) -> Settings:
    """Server settings whose tick correction matches the emulated firmware (and, as in the
    demo, a longer wait for answers: the emulator shares this process's GIL)."""
    config = board.emulator.config
    known = set(Settings.model_fields)
    return server_settings(board, control_hz=config.control_hz,
                           repeated_counts=repeats_counts(config), transaction_timeout=0.2,
                           **{k: v for k, v in values.items() if k in known})


@pytest.fixture
def board() -> Iterator[EmulatorHandle]:
    """The stock board behind a real pty."""
    handle = serve_pty(Emulator(emulator_config()))
    yield handle
    handle.close()



def run_mode(client: TestClient) -> None:
    assert client.post("/api/mode", json={"mode": "run"}).status_code == 200
    controller = controller_of(client)
    wait_for(lambda: controller.latest_odometry is not None, what="odometry in Run")


def drive(client: TestClient, linear: float, angular: float, seconds: float,
          *, lossy: bool = False) -> None:
    """Hold a velocity (renewed well inside the command timeout), then stop and settle.

    lossy: a 504 (that command's answer was lost on the way back) is expected now and then."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        answer = client.post("/api/velocity", json={"linear": linear, "angular": angular})
        assert answer.status_code in ((200, 504) if lossy else (200,)), answer.text
        time.sleep(0.1)
    client.post("/api/velocity", json={"linear": 0.0, "angular": 0.0})
    settle(client)


def settle(client: TestClient) -> None:
    """Wait until the wheels have stopped for several answers (the PID dithers a tick or two)."""
    controller = controller_of(client)
    still: list[int] = []

    def stopped() -> bool:
        message = controller.latest_odometry
        assert message is not None
        if still[-1:] != [message["seq"]]:
            ticks = message["ticks"]
            still.append(message["seq"] if max(map(abs, ticks.values())) <= 5 else -1)
        return len(still) >= 5 and all(s >= 0 for s in still[-5:])

    wait_for(stopped, timeout=10.0, what="the robot at rest")


def truth(board: EmulatorHandle) -> tuple[float, float, float]:
    with board.lock:
        pose = board.emulator.ground_truth
    return pose.x, pose.y, pose.theta


@pytest.mark.parametrize("linear", [0.3, 0.0], ids=["arc", "spin"])
def test_slow_turn_host_heading_within_two_percent(board: EmulatorHandle, linear: float) -> None:
    with running_client(settings_for(board)) as client:
        run_mode(client)
        drive(client, linear, 0.3, 6.0)
        message = controller_of(client).latest_odometry
        assert message is not None
        true_theta = truth(board)[2]
        host = message["pose"]["theta_unwrapped"]
        firmware = message["firmware"]["theta"]
        print(f"truth {true_theta:.4f} rad, host {host:.4f}, board {firmware:.4f}")
        assert true_theta > 1.0
        assert abs(host - true_theta) <= 0.02 * true_theta, (host, true_theta)
        assert abs(firmware - true_theta) > 0.5 * true_theta, "the board misses a slow turn"
        assert message["pose"]["theta"] == pytest.approx(math.remainder(host, math.tau))


def test_lost_answers_counted_bridged_and_inflating_covariance(board: EmulatorHandle) -> None:
    # A 504 delays the test's next renewal; a longer command timeout keeps the robot on its
    # arc instead of stopping and starting again right at the gap (the reckoner bridges a gap
    # with the curvature either side, which a start or stop inside it would change).
    with running_client(settings_for(board, command_timeout=2.0)) as client:
        controller = controller_of(client)
        collector = OdometryCollector()
        controller.bus.add_listener(collector)
        run_mode(client)
        with board.lock:  # about 2 % of the board's answers arrive with a bad CRC
            board.to_host.corrupt_rate = 0.02 / 41
        drive(client, 0.3, 0.3, 10.0, lossy=True)
        with board.lock:
            board.to_host.corrupt_rate = 0.0
        settle(client)
        final = controller.latest_odometry
        assert final is not None
        lost = controller.odometry.lost_total
        assert lost >= 3, "the fault injection lost too few answers to say anything"
        assert 1 <= final["gaps"] <= lost
        error = abs(math.remainder(final["pose"]["theta_unwrapped"] - truth(board)[2], math.tau))
        stats = controller.link.stats
        print(f"lost {lost} answers in {len(collector.messages)}, gaps {final['gaps']}, "
              f"heading error {error:.4f} rad, stalls {stats.stalls}, timeouts {stats.timeouts}")
        assert error < 0.015  # measured: 0.0002-0.006 rad over this 3 rad arc (13 runs)
        messages = collector.messages
        yaw = [m["pose"]["covariance"][35] for m in messages]
        steps = [(b["gaps"] > a["gaps"], yaw_b - yaw_a)
                 for a, b, yaw_a, yaw_b in zip(messages, messages[1:], yaw, yaw[1:], strict=False)]
        across = [grow for gap, grow in steps if gap]
        normal = [grow for gap, grow in steps if not gap]
        assert across and min(across) > 0, "every gap inflates the heading variance"
        assert np.mean(across) > 2 * np.mean(normal), "by more than a step without a gap"
        assert min(normal) >= 0, "the heading variance never shrinks between resets"


def test_messages_carry_covariance_board_pose_and_gaps(board: EmulatorHandle) -> None:
    with running_client(settings_for(board)) as client:
        run_mode(client)
        drive(client, 0.3, 0.0, 1.5)
        message = client.get("/api/odometry").json()
        assert set(message["firmware"]) >= {"x", "y", "theta"}
        assert {"ticks", "delta_ms", "gaps"} <= set(message)
        for part in ("pose", "twist"):
            grid = np.array(message[part]["covariance"]).reshape(6, 6)
            assert np.array_equal(grid, grid.T) and np.linalg.eigvalsh(grid).min() >= -1e-15
        assert message["pose"]["covariance"][0] > 0
        state = client.get("/api/state").json()
        assert state["odometry"]["pose"]["x"] == pytest.approx(message["pose"]["x"], abs=0.01)
        assert "truth" not in state, "ground truth is for the demo only"


def test_reset_sets_the_host_pose_and_leaves_the_board(board: EmulatorHandle) -> None:
    with running_client(settings_for(board)) as client:
        run_mode(client)
        drive(client, 0.3, 0.0, 1.5)
        before = client.get("/api/odometry").json()
        answer = client.post("/api/odometry/reset", json={"x": 1.0, "y": 2.0, "theta": 0.5})
        assert answer.status_code == 200
        body = answer.json()
        assert body["pose"] == {"x": 1.0, "y": 2.0, "theta": 0.5}
        assert body["firmware_reset"] is False and "unchanged" in body["note"]
        controller = controller_of(client)
        seq = before["seq"]
        wait_for(lambda: controller.latest_odometry["seq"] > seq + 2, what="new odometry")
        after = client.get("/api/odometry").json()
        assert after["pose"]["x"] == pytest.approx(1.0, abs=1e-3)
        assert after["pose"]["covariance"][0] < before["pose"]["covariance"][0] / 100
        assert after["gaps"] == 0
        assert after["firmware"]["x"] == pytest.approx(before["firmware"]["x"], abs=1e-3)
        assert client.post("/api/odometry/reset").json()["pose"] == {"x": 0.0, "y": 0.0,
                                                                     "theta": 0.0}
        for bad in ({"x": "1"}, {"theta": 1e9}, {"z": 0.0}):
            assert client.post("/api/odometry/reset", json=bad).status_code == 422


def test_config_robot_applies_from_the_next_answer_and_a_refused_one_not() -> None:
    handle = serve_pty(Emulator(emulator_config(**FIXED)))
    try:
        with running_client(settings_for(handle, **FIXED)) as client:
            controller = controller_of(client)
            robot = client.get("/api/config/robot").json()  # the demo profile's, for stock
            x4 = {**robot, "ticks_per_revolution_left": 76600}  # a fixed board counts ×4 both
            assert client.put("/api/config/robot", json=x4).status_code == 200
            run_mode(client)
            drive(client, 0.3, 0.0, 1.0)
            doubled = {**x4,
                       "wheel_circumference_left": 2 * x4["wheel_circumference_left"],
                       "wheel_circumference_right": 2 * x4["wheel_circumference_right"]}
            refused = client.put("/api/config/robot", json=doubled)  # in Run: NotAvailable
            assert refused.status_code == 409
            x0, truth0 = controller.latest_odometry["pose"]["x"], truth(handle)[0]
            drive(client, 0.3, 0.0, 1.0)
            x1, truth1 = controller.latest_odometry["pose"]["x"], truth(handle)[0]
            assert x1 - x0 == pytest.approx(truth1 - truth0, rel=0.03)
            assert client.post("/api/mode", json={"mode": "config"}).status_code == 200
            assert client.put("/api/config/robot", json=doubled).status_code == 200
            run_mode(client)
            drive(client, 0.3, 0.0, 1.0)
            x2, truth2 = controller.latest_odometry["pose"]["x"], truth(handle)[0]
            assert x2 - x1 == pytest.approx(2 * (truth2 - truth1), rel=0.03)
    finally:
        handle.close()
