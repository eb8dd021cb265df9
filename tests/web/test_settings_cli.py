"""Settings and the CLI: flags over env, hardware limits refused, the ready line, --crc off."""

from __future__ import annotations

import asyncio
import socket
import subprocess
import sys
from pathlib import Path

import pytest
from pydantic import ValidationError

from emulator import DEMO_PROFILE_PATH
from emulator.transport import EmulatorHandle
from p3dx_web.cli import main, ready_line, serve, settings_from_args
from p3dx_web.core.addresses import PortInUse, reachable_hosts
from p3dx_web.core.settings import Settings
from protocol import CRC_SKIP, crc_field

from .conftest import running_client, server_settings

REPO = Path(__file__).resolve().parents[2]
CLI = "import sys; from p3dx_web.cli import main; sys.exit(main())"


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


def test_serving_a_network_prints_reachable_addresses_with_a_token() -> None:
    settings = settings_from_args(["--host", "0.0.0.0"])
    assert settings.token
    line = ready_line(settings, 8000, hosts=["192.168.1.5", "127.0.0.1"])
    assert line == (f"p3dx-web: dashboard at http://192.168.1.5:8000/?token={settings.token} "
                    f"(also http://127.0.0.1:8000/?token={settings.token})")
    local = settings_from_args([])
    assert ready_line(local, 8000) == "p3dx-web: dashboard at http://127.0.0.1:8000/"


def test_a_wildcard_host_lists_this_machines_addresses_loopback_last() -> None:
    hosts = reachable_hosts("0.0.0.0")
    assert hosts[-1] == "127.0.0.1"
    assert not [h for h in hosts[:-1] if h.startswith("127.")]
    assert len(hosts) == len(set(hosts))
    machine = {info[4][0] for info in socket.getaddrinfo(socket.gethostname(), None,
                                                         socket.AF_INET)}
    outside = machine - {"127.0.0.1", "127.0.1.1"}
    if outside:  # the host name resolves to an interface address: it must be offered
        assert outside & set(hosts), (outside, hosts)
    assert reachable_hosts("10.1.2.3") == ["10.1.2.3"]
    assert reachable_hosts("::1") == ["[::1]"]


@pytest.mark.parametrize("flag", ["--port", "--viser-port"])
def test_a_busy_port_is_one_line_naming_the_flag_and_exit_2(flag: str) -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen(1)
        busy = str(taken.getsockname()[1])
        ports = {"--port": "0", "--viser-port": "0", flag: busy}
        args = ["--demo", *(item for pair in ports.items() for item in pair)]
        done = subprocess.run([sys.executable, "-c", CLI, *args], capture_output=True,
                              text=True, timeout=60, cwd=REPO)
    assert done.returncode == 2, (done.stdout, done.stderr)
    assert done.stdout == ""
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert busy in lines[0] and f"{flag} PORT" in lines[0] and "in use" in lines[0]


def test_viser_moving_to_another_port_is_refused_not_followed() -> None:
    """viser takes the next free port by itself; the server must not (the page and the
    operator expect the port they asked for)."""
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen(1)
        busy = taken.getsockname()[1]
        settings = Settings(serial="/dev/null-p3dx-none", port=0, viser_port=busy)
        with pytest.raises(PortInUse, match="--viser-port"):
            asyncio.run(serve(settings))  # past the CLI's check: viser itself finds it busy


def test_help_speaks_to_the_user(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["--help"])
    assert exit_info.value.code == 0
    text = capsys.readouterr().out
    assert "--demo" in text and "P3DX_" in text and "examples:" in text
    assert "Settings" not in text and "`" not in text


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
