"""Settings and the CLI: flags over env, hardware limits refused, the ready line, --crc off."""

from __future__ import annotations

from pathlib import Path

import pytest
from pydantic import ValidationError

from emulator import DEMO_PROFILE_PATH
from emulator.transport import EmulatorHandle
from p3dx_web.cli import main, ready_line, settings_from_args
from p3dx_web.settings import Settings
from protocol import CRC_SKIP, crc_field

from .conftest import running_client, server_settings


@pytest.mark.parametrize(("field", "value", "says"), [
    ("max_linear", 1.3, "1.2"), ("max_angular", 6.0, "5.2"), ("poll_hz", 0.0, "greater"),
    ("command_timeout", float("nan"), "finite"),
])
def test_settings_refuse_out_of_range(field: str, value: float, says: str) -> None:
    with pytest.raises(ValidationError, match=says):
        Settings(**{field: value})


def test_cli_refuses_a_limit_above_the_hardware(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--max-linear", "2.0", "--no-viser"]) == 2
    assert "1.2" in capsys.readouterr().err


def test_flags_map_onto_settings_and_env_fills_the_rest(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("P3DX_COMMAND_TIMEOUT", "0.3")
    settings = settings_from_args(["--serial", "socket://127.0.0.1:5760", "--crc", "off",
                                   "--poll-hz", "25", "--allow-origin", "http://a.example"])
    assert settings.serial == "socket://127.0.0.1:5760"
    assert settings.crc is False and settings.poll_hz == 25.0
    assert settings.command_timeout == 0.3
    assert settings.allow_origin == ["http://a.example"]
    assert settings.host == "127.0.0.1" and settings.token is None


def test_serving_a_network_gets_a_token_in_the_ready_line() -> None:
    settings = settings_from_args(["--host", "0.0.0.0"])
    assert settings.token
    assert ready_line(settings, 8000) == (
        f"p3dx-web: dashboard at http://127.0.0.1:8000/?token={settings.token}"
    )
    local = settings_from_args([])
    assert ready_line(local, 8000) == "p3dx-web: dashboard at http://127.0.0.1:8000/"


def test_crc_off_sends_the_skip_value(board: EmulatorHandle) -> None:
    with running_client(server_settings(board, crc=False)) as client:
        assert client.get("/api/state").json()["mode"] == "config"
        with board.lock:
            frames = [f.raw for f in board.emulator.received]
    assert frames and all(crc_field(raw) == CRC_SKIP for raw in frames)


def test_cli_refuses_a_bad_profile(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    profile = tmp_path / "bad.toml"
    profile.write_text(DEMO_PROFILE_PATH.read_text().replace("baseline = ", "baseline = -"))
    assert main(["--profile", str(profile), "--no-viser"]) == 2
    assert "baseline" in capsys.readouterr().err


def test_firmware_is_stock_unless_told_fixed(monkeypatch: pytest.MonkeyPatch) -> None:
    assert settings_from_args([]).firmware == "stock"
    assert settings_from_args(["--firmware", "fixed"]).firmware == "fixed"
    monkeypatch.setenv("P3DX_FIRMWARE", "fixed")
    assert settings_from_args([]).firmware == "fixed"
    with pytest.raises(SystemExit):
        settings_from_args(["--firmware", "patched"])
