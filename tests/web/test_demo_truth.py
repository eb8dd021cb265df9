"""The demo's ground truth in /api/state, the drift of each estimate, and --demo-profile."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from p3dx_web.cli import main
from p3dx_web.core.settings import Settings
from tests.web.conftest import controller_of, running_client
from tests.web.test_host_odometry import drive, run_mode


def test_demo_state_shows_truth_and_drift_and_reset_rebases_the_truth() -> None:
    with running_client(Settings(demo=True, viser=False)) as client:
        run_mode(client)
        drive(client, 0.3, 0.3, 4.0, lossy=True)  # a loaded machine may lose an answer
        state = client.get("/api/state").json()
        truth, drift = state["truth"], state["drift"]
        print(f"truth {truth}, drift {drift}")
        assert truth["theta"] > 0.8
        assert drift["host"]["position"] < 0.03
        assert abs(drift["host"]["heading"]) < 0.02 * truth["theta"]
        assert abs(drift["firmware"]["heading"]) > 0.5 * truth["theta"], "the board misses it"
        pose = state["odometry"]["pose"]
        assert math.hypot(pose["x"] - truth["x"], pose["y"] - truth["y"]) < 0.03
        assert client.post("/api/odometry/reset", json={"x": 5.0}).status_code == 200
        rebased = client.get("/api/state").json()["truth"]
        assert rebased["x"] == pytest.approx(5.0, abs=0.01)
        assert rebased["y"] == pytest.approx(0.0, abs=0.01)
        assert rebased["theta"] == pytest.approx(0.0, abs=0.01)


def test_demo_profile_sets_the_emulated_physics(tmp_path: Path) -> None:
    profile = tmp_path / "wide.toml"
    profile.write_text("[emulator]\ntrue_baseline = 0.3465\n")
    with running_client(Settings(demo=True, viser=False, demo_profile=profile)) as client:
        board = client.app.state.demo  # type: ignore[attr-defined]
        assert board.config.true_baseline == 0.3465  # as the board's process reported it
        assert controller_of(client).config.robot.baseline == pytest.approx(0.33)


def test_a_bad_demo_profile_stops_the_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                          ) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[emulator]\ntrue_baseline = -1\n")
    assert main(["--demo", "--demo-profile", str(bad), "--port", "0"]) == 2
    assert "true_baseline" in capsys.readouterr().err
    (tmp_path / "none.toml").write_text("[robot]\n")
    assert main(["--demo", "--demo-profile", str(tmp_path / "none.toml")]) == 2
