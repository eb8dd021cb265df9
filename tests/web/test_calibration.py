"""Odometry calibration through the wire: the demo server, the faithful emulator, real time.

The emulated robot is not the one its profile describes: its true baseline is 5 % larger
and its right wheel 1 % larger than configured (its `[emulator]` table, as `--demo-profile`
gives it), with slip noise on; and the profile sets the left encoder as if it counted ×4.
The wheel check must find the ×2/×4 mismatch, the squares the geometry, and a verification
run after the board's reset must show E_max,syst down at least tenfold.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from p3dx_web.control.profile import DEMO_PROFILE_PATH, load_requests
from p3dx_web.core.settings import Settings
from protocol import ConfigRobot

from .conftest import controller_of, running_client, wait_for

pytestmark = pytest.mark.slow
CONFIGURED_CIRCUMFERENCE = 0.6126105674500097
PHYSICS = f"""[emulator]
true_baseline = {0.33 * 1.05!r}
true_wheel_circumference_left = {CONFIGURED_CIRCUMFERENCE!r}
true_wheel_circumference_right = {CONFIGURED_CIRCUMFERENCE * 1.01!r}
slip_noise = 0.02
seed = 11
"""


def write_profiles(tmp_path: Path, *, wrong_left_ticks: bool) -> tuple[Path, Path]:
    """(profile, demo profile): the demo's profile (left ticks set ×4 if asked), the physics."""
    text = DEMO_PROFILE_PATH.read_text()
    if wrong_left_ticks:
        text = text.replace("ticks_per_revolution_left = 38300",
                            "ticks_per_revolution_left = 76600")
    profile = tmp_path / "robot.toml"
    profile.write_text(text)
    physics = tmp_path / "physics.toml"
    physics.write_text(PHYSICS)
    return profile, physics


def run_mode(client: TestClient) -> None:
    """Run mode with fresh odometry (after start-up or a power cycle)."""
    controller = controller_of(client)
    wait_for(lambda: controller.mode.value == "config"
             and not controller.model.profile_pending, timeout=10,
             what="the board in Config with its profile")
    assert client.post("/api/mode", json={"mode": "run"}).status_code == 200
    stamp = time.time()
    wait_for(lambda: (controller.latest_odometry or {}).get("stamp", 0) > stamp + 0.2,
             timeout=10, what="odometry in Run")


def power_cycle(client: TestClient) -> None:
    """The emulated board's reset: it comes up in Config and takes the profile."""
    assert client.post("/api/demo/power-cycle").status_code == 200
    run_mode(client)


def finish(client: TestClient, timeout: float, until: str = "done") -> dict[str, Any]:
    """Wait for the procedure to reach `until`; a run the loaded machine failed (a stalled
    link, an odometry gap) is repeated, as an operator would."""
    deadline = time.monotonic() + timeout
    repeats = 0
    while time.monotonic() < deadline:
        state = client.get("/api/calibration").json()
        if state["state"] == until:
            state["repeats"] = repeats
            return state
        if state["state"] == "run_failed":
            print("repeating:", state["reason"])
            back_to_run(client)
            answer = client.post("/api/calibration/next")
            if answer.status_code == 202:
                repeats += 1
                assert repeats <= 20, state["reason"]
            else:  # the link stalled again meanwhile: try once more
                assert answer.status_code == 409, answer.text
        assert state["state"] in ("driving", "awaiting_measurement", "run_failed"), state
        time.sleep(0.2)
    pytest.fail(f"calibration not done after {timeout} s: {state}")


def back_to_run(client: TestClient) -> None:
    """Run again after a failure (a stall may have let the watchdog stop the board)."""
    mode = client.get("/api/state").json()["mode"]
    if mode == "emergency":
        client.post("/api/emergency", json={"active": False})
    if client.get("/api/state").json()["mode"] != "run":
        client.post("/api/mode", json={"mode": "run"})
    wait_for(lambda: (state := client.get("/api/state").json())["mode"] == "run"
             and not state["link"]["stalled"], timeout=20, what="Run again, the link answering")


def post_raw(client: TestClient, path: str, body: str) -> Any:
    """POST a JSON text as it is (NaN and Infinity included)."""
    return client.post(path, content=body, headers={"content-type": "application/json"})


def robot_of(path: Path) -> ConfigRobot:
    return next(r for r in load_requests(path) if isinstance(r, ConfigRobot))


@pytest.mark.timeout(1500)  # real time: a wheel check, four squares, repeats when loaded
def test_wheel_check_then_umbmark_cuts_the_systematic_error_tenfold(tmp_path: Path) -> None:
    profile, physics = write_profiles(tmp_path, wrong_left_ticks=True)
    settings = Settings(demo=True, viser=False, foxglove=False, profile=profile,
                        demo_profile=physics)
    with running_client(settings) as client:
        controller = controller_of(client)
        run_mode(client)
        # the wheel check: the left encoder counts ×2 where ×4 was set
        answer = client.post("/api/calibration/wheel-check",
                             json={"distance": 1.0, "measure": "truth"})
        assert answer.status_code == 202, answer.text
        wheel = finish(client, 60)["wheel_check"]
        print("wheel check:", wheel["advice"], wheel["left"]["ratio"], wheel["right"]["ratio"])
        assert wheel["mismatch"] and wheel["left"]["mode_mismatch"]
        assert wheel["left"]["suggested"] == 38300 and not wheel["right"]["mode_mismatch"]
        assert controller.odometry.reckoner.latest_geometry.ticks_per_revolution_left == 38300
        assert robot_of(profile).ticks_per_revolution_left == 38300  # written back
        refused = client.post("/api/calibration", json={"side": 1.0, "runs": 1,
                                                        "measure": "truth"})
        assert refused.status_code == 409 and "reset the board" in refused.text
        power_cycle(client)  # the board takes the profile
        assert controller.config.robot.ticks_per_revolution_left == 38300

        # the squares, measured from the ground truth
        answer = client.post("/api/calibration", json={"side": 1.0, "runs": 1,
                                                       "measure": "truth"})
        assert answer.status_code == 202, answer.text
        before = finish(client, 400)
        result = before["result"]
        print("before:", {k: result[k] for k in ("e_max_syst", "alpha", "beta", "e_d", "e_b")},
              "repeats", before["repeats"])
        assert result["alpha"] > 0 and result["beta"] > 0  # wider baseline, larger right wheel
        print("runs:", [(r["direction"], r["error"], r.get("gaps")) for r in before["runs"]])
        assert result["e_b"] == pytest.approx(1.05, abs=0.01)
        assert result["e_d"] == pytest.approx(1.01, abs=0.004)
        assert all(r["gaps"] == 0 for r in before["runs"])  # runs with lost answers redone
        applied = client.post("/api/calibration/apply")
        assert applied.status_code == 200, applied.text
        corrected = controller.odometry.reckoner.latest_geometry
        assert corrected.baseline == pytest.approx(0.3465, rel=0.01)  # the host, at once
        assert robot_of(profile).baseline == corrected.baseline  # and the profile file
        assert (tmp_path / "robot.toml.bak").exists()
        assert applied.json()["applied"]["board_has_it"] is False
        assert str(corrected.baseline) in client.get("/api/calibration/profile.toml").text
        assert client.post("/api/calibration/apply").status_code == 409  # once

        power_cycle(client)
        assert client.get("/api/calibration").json()["applied"]["board_has_it"] is True
        answer = client.post("/api/calibration", json={"side": 1.0, "runs": 1,
                                                       "measure": "truth"})
        assert answer.status_code == 202, answer.text
        after = finish(client, 400)
        print("runs:", [(r["direction"], r["error"], r.get("gaps")) for r in after["runs"]])
        ratio = after["result"]["e_max_syst"] / result["e_max_syst"]
        print(f"E_max,syst before {result['e_max_syst']:.4f} m, after "
              f"{after['result']['e_max_syst']:.4f} m: ratio {ratio:.3f}")
        assert ratio <= 0.1
        assert [h["e_max_syst"] for h in after["history"]] == [
            result["e_max_syst"], after["result"]["e_max_syst"]]


@pytest.mark.timeout(600)
def test_bad_input_a_stop_mid_square_and_abandon_change_nothing(tmp_path: Path) -> None:
    profile, physics = write_profiles(tmp_path, wrong_left_ticks=False)
    settings = Settings(demo=True, viser=False, foxglove=False, profile=profile,
                        demo_profile=physics)
    with running_client(settings) as client:
        controller = controller_of(client)
        geometry = controller.odometry.reckoner.latest_geometry
        text = profile.read_text()
        for body in ('{"side": 0.0}', '{"side": Infinity}', '{"runs": 0}', '{"side": "2"}',
                     '{"measure": "guess"}', '{"speed": 1}', '{"side": 1, "runs": 2.5}'):
            assert post_raw(client, "/api/calibration", body).status_code == 422, body
        assert client.post("/api/calibration", json={}).status_code == 409  # not in Run
        run_mode(client)
        assert client.post("/api/calibration/measurement",
                           json={"x": 0.0, "y": 0.0}).status_code == 409  # nothing waits
        assert client.post("/api/calibration/apply").status_code == 409
        answer = client.post("/api/calibration", json={"side": 0.5, "runs": 1,
                                                       "measure": "operator"})
        assert answer.status_code == 202, answer.text
        assert client.post("/api/calibration", json={}).status_code == 409  # one at a time
        wait_for(lambda: (controller.latest_odometry or {}).get("motion", {}) or {},
                 timeout=5, what="the square under way")
        time.sleep(1.0)
        assert client.post("/api/emergency", json={"active": True}).status_code == 200
        state = wait_for(lambda: (s := client.get("/api/calibration").json())["state"]
                         == "run_failed" and s, timeout=5, what="the run failed")
        assert "emergency" in state["reason"] and state["runs"][0]["state"] == "failed"
        assert client.post("/api/calibration/next").status_code == 409  # e-stop latched
        assert client.post("/api/emergency", json={"active": False}).status_code == 200
        back_to_run(client)
        assert client.post("/api/calibration/next").status_code == 202  # repeated
        state = finish(client, 120, until="awaiting_measurement")
        assert state["runs"][0]["attempts"] == 2 + state["repeats"]
        for silly in ('{"x": 5.0, "y": 0.0}', '{"x": NaN, "y": 0.0}', '{"x": 1.0}',
                      '{"x": 200.0, "y": 0.0}', '{"x": "1", "y": 0}'):
            answer = post_raw(client, "/api/calibration/measurement", silly)
            assert answer.status_code == 422, silly
        unchanged = client.get("/api/calibration").json()
        assert unchanged["state"] == "awaiting_measurement"
        assert unchanged["runs"][0]["measured"] is None
        odometry = state["runs"][0]["odometry"]
        answer = client.post("/api/calibration/measurement",
                             json={"x": odometry["x"] + 0.1, "y": odometry["y"] - 0.05})
        assert answer.status_code == 200
        assert answer.json()["state"] == "ready"  # the next run waits for the operator
        assert answer.json()["runs"][0]["error"] == pytest.approx({"x": 0.1, "y": -0.05})
        abandoned = client.delete("/api/calibration").json()
        assert abandoned["state"] == "abandoned" and abandoned["result"] is None
        assert client.post("/api/calibration/apply").status_code == 409
        assert controller.odometry.reckoner.latest_geometry == geometry
        assert profile.read_text() == text
        assert client.post("/api/calibration/wheel-check",
                           json={"measure": "truth", "distance": 0.5}).status_code == 202
        assert client.delete("/api/calibration").json()["state"] == "abandoned"  # mid-drive
        wait_for(lambda: controller.wire_command.linear == 0.0, what="zero after abandoning")


def test_a_motion_cancel_between_two_legs_stops_the_square(tmp_path: Path) -> None:
    """DELETE /api/motion that lands after one leg is done and before the next starts (the
    calibration's own loop has not seen it yet) still ends the run: nothing drives on."""
    profile, physics = write_profiles(tmp_path, wrong_left_ticks=False)
    settings = Settings(demo=True, viser=False, foxglove=False, profile=profile,
                        demo_profile=physics)
    with running_client(settings) as client:
        controller = controller_of(client)
        runner = client.app.state.motions  # type: ignore[attr-defined]
        run_mode(client)
        answer = client.post("/api/calibration", json={"side": 0.5, "runs": 1,
                                                       "measure": "operator"})
        assert answer.status_code == 202, answer.text
        wait_for(lambda: runner.motion is not None and runner.motion.state.value == "done",
                 timeout=30, interval=0.001, what="the first leg done")
        deleted = client.delete("/api/motion")
        state = wait_for(lambda: (s := client.get("/api/calibration").json())["state"]
                         == "run_failed" and s, timeout=5, what="the run failed")
        motions = runner.cancels
        time.sleep(1.0)
        still = runner.motion
        wait_for(lambda: controller.wire_command.linear == 0.0, what="zero")
    assert deleted.status_code == 200
    assert "cancelled" in state["reason"] and state["runs"][0]["state"] == "failed"
    assert still is None or not still.running  # no leg started after the cancel
    assert runner.cancels == motions
