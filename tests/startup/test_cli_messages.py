"""Start-up refusals as the CLI prints them: one line naming the flag, env var or file key,
what is allowed and why; the ready line names Foxglove and the recording; a QR code for a
phone when listening beyond loopback."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import segno

from emulator import DEMO_PROFILE_PATH
from p3dx_web.cli import _show_qr, ready_line, settings_from_args
from p3dx_web.startup.qr import qr_text

REPO = Path(__file__).resolve().parents[2]
CLI = "import sys; from p3dx_web.cli import main; sys.exit(main())"
QUIET = ["--port", "0", "--no-viser", "--no-foxglove", "--serial", "/dev/null-p3dx-none"]


def cli(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", CLI, *args], capture_output=True, text=True,
                          timeout=60, cwd=REPO,
                          env={**os.environ, "PYTHONPATH": str(REPO), **(env or {})})


def one_line(done: subprocess.CompletedProcess[str]) -> str:
    assert done.returncode == 2, (done.stdout, done.stderr)
    assert done.stdout == ""
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    for leak in ("Value error", "Input should", "__init__", "validation error", "pydantic",
                 "Traceback", "settings:"):
        assert leak not in lines[0], lines[0]
    return lines[0]


def test_a_limit_above_the_hardware_names_the_flag_the_range_and_why() -> None:
    line = one_line(cli("--max-linear", "5", *QUIET))
    assert line.startswith("p3dx-web: --max-linear 5")
    assert "at most 1.2" in line and "top speed" in line
    line = one_line(cli("--max-angular", "9", *QUIET))
    assert "--max-angular 9" in line and "at most 5.2" in line


def test_an_env_var_is_named_as_the_env_var() -> None:
    line = one_line(cli(*QUIET, env={"P3DX_POLL_HZ": "fast"}))
    assert "P3DX_POLL_HZ fast: must be a number above 0 and at most 140" in line


def test_speed_is_the_replay_speed_and_refused_without_a_replay() -> None:
    line = one_line(cli("--speed", "2", "--demo", "--port", "0"))
    assert "--speed 2" in line and "--replay FILE" in line and "--max-linear" in line


def test_an_unknown_flag_is_refused() -> None:
    done = cli("--sped", "2", "--demo")
    assert done.returncode == 2 and "unrecognized arguments: --sped" in done.stderr


@pytest.mark.parametrize(("text", "says"), [
    ("[robot]\nbaseline = 0.3\n", "[robot] is missing wheel_circumference_left, "
                                  "wheel_circumference_right, ticks_per_revolution_left, "
                                  "ticks_per_revolution_right"),
    ("[robot]\nbaselin = 0.3\n", "[robot] has no key baselin; its keys are baseline"),
    ("[robot\n", "is not valid TOML"),
    (DEMO_PROFILE_PATH.read_text().replace("baseline = 0.33", "baseline = -0.33"),
     "[robot] baseline = -0.33: must be above 0 (m between the wheels"),
    (DEMO_PROFILE_PATH.read_text().replace("= 38300", "= 1.5"),
     "[robot] ticks_per_revolution_left = 1.5: must be a whole number (encoder counts"),
    (DEMO_PROFILE_PATH.read_text().replace("voltage_red = 11.5", "voltage_red = 0.0"),
     "[led] voltage_red = 0.0: must be above 0 V (the board cannot enter Run with 0 V or less)"),
    (DEMO_PROFILE_PATH.read_text().replace("[pid.cross]", "[pid.crosss]"),
     "no [pid.cross] table"),
])
def test_a_bad_profile_names_the_table_and_key(tmp_path: Path, text: str, says: str) -> None:
    profile = tmp_path / "robot.toml"
    profile.write_text(text)
    line = one_line(cli("--profile", str(profile), *QUIET))
    assert line.startswith(f"p3dx-web: profile {profile}")
    assert says in line, line


def test_a_missing_profile_says_it_cannot_be_read(tmp_path: Path) -> None:
    line = one_line(cli("--profile", str(tmp_path / "none.toml"), *QUIET))
    assert "cannot read it (No such file or directory)" in line


def test_the_ready_line_names_foxglove_and_the_recording() -> None:
    settings = settings_from_args(["--demo"])
    line = ready_line(settings, 8000, hosts=["127.0.0.1"], foxglove="ws://127.0.0.1:8765",
                      recording="recordings/p3dx-20261221T120000.000Z.mcap")
    assert line == ("p3dx-web: dashboard at http://127.0.0.1:8000/; Foxglove at "
                    "ws://127.0.0.1:8765; recording to "
                    "recordings/p3dx-20261221T120000.000Z.mcap")


def test_the_qr_code_holds_the_url_with_its_token() -> None:
    url = "http://192.168.1.20:8000/?token=0123456789abcdef0123456789abcdef"
    text = qr_text(url)
    assert "\x1b" not in text  # no colour codes: it reads the same in the journal
    expected = segno.make(url, error="l", micro=False)
    rows = [row for row in expected.matrix_iter(border=2)]
    assert len(text.splitlines()) == (len(rows) + 1) // 2
    assert set(text) <= {"█", "▀", "▄", " ", "\n"}


def test_the_qr_code_is_shown_beyond_loopback_only(capsys: pytest.CaptureFixture[str]) -> None:
    wide = settings_from_args(["--host", "0.0.0.0"])
    url = f"http://192.168.1.20:8000/?token={wide.token}"
    _show_qr(wide, url)
    out = capsys.readouterr().out
    assert out.startswith("p3dx-web: for a phone on this network, scan:\n")
    assert qr_text(url) in out
    _show_qr(wide, f"http://127.0.0.1:8000/?token={wide.token}")  # the loopback address
    _show_qr(settings_from_args([]), "http://127.0.0.1:8000/")
    assert capsys.readouterr().out == ""


def test_a_real_demo_prints_foxglove_and_recording_in_its_ready_line(tmp_path: Path) -> None:
    """The real server, started and stopped: its ready line, and no QR code on loopback."""
    process = subprocess.Popen(
        [sys.executable, "-c", CLI, "--demo", "--port", "0", "--viser-port", "0",
         "--foxglove-port", "0", "--record", str(tmp_path)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO,
        env={**os.environ, "PYTHONPATH": str(REPO), "P3DX_FOXGLOVE": "true"})
    try:
        assert process.stdout is not None
        ready = process.stdout.readline()
    finally:
        process.terminate()
        rest, _ = process.communicate(timeout=60)
    assert "dashboard at http://127.0.0.1:" in ready
    assert "; Foxglove at ws://127.0.0.1:" in ready
    recording = ready.rstrip().partition("; recording to ")[2]
    assert recording == f"{tmp_path}/" or (recording.startswith(f"{tmp_path}/p3dx-")
                                           and recording.endswith(".mcap")), ready
    assert "█" not in rest
