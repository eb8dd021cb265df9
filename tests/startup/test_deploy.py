"""deploy/: the systemd unit passes `systemd-analyze verify`, and the environment file holds
only real settings that start a server reachable beyond loopback."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from p3dx_web.cli import settings_from_args
from p3dx_web.core.settings import Settings

REPO = Path(__file__).resolve().parents[2]
UNIT = REPO / "deploy" / "p3dx-web.service"
ENV_FILE = REPO / "deploy" / "p3dx-web.env"


def env_values() -> dict[str, str]:
    values: dict[str, str] = {}
    for line in ENV_FILE.read_text().splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            key, _, value = line.partition("=")
            values[key] = value
    return values


def test_the_environment_file_holds_only_settings(monkeypatch: pytest.MonkeyPatch) -> None:
    values = env_values()
    fields = {f"P3DX_{name.upper()}" for name in Settings.model_fields}
    assert set(values) <= fields, set(values) - fields
    commented = [line.lstrip("#").partition("=")[0] for line in ENV_FILE.read_text().splitlines()
                 if line.startswith("#P3DX_")]
    assert set(commented) <= fields, set(commented) - fields
    for key in [k for k in os.environ if k.startswith("P3DX_")]:
        monkeypatch.delenv(key)
    for key, value in values.items():
        monkeypatch.setenv(key, value)
    settings = settings_from_args([])
    assert settings.host == "0.0.0.0" and settings.token  # beyond loopback: a token
    assert settings.serial == "auto" and settings.wait and settings.record


def test_systemd_accepts_the_unit(tmp_path: Path) -> None:
    analyze = shutil.which("systemd-analyze")
    if analyze is None:
        pytest.skip("systemd-analyze is not installed: the unit is not checked")
    script = Path(sys.executable).with_name("p3dx-web")
    unit = UNIT.read_text()
    assert "ExecStart=/home/robot/p3dx-web/.venv/bin/p3dx-web" in unit
    here = (unit.replace("/home/robot/p3dx-web/.venv/bin/p3dx-web", str(script))
            .replace("/home/robot/p3dx-web", str(tmp_path))
            .replace("/etc/p3dx-web/p3dx-web.env", str(ENV_FILE))
            .replace("User=robot", "User=root"))
    (tmp_path / "p3dx-web.service").write_text(here)
    (tmp_path / "broken.service").write_text("[Service]\nBogusKey=1\nExecStart=/bin/true\n")
    done = subprocess.run([analyze, "verify", str(tmp_path / "p3dx-web.service"),
                           str(tmp_path / "broken.service")],
                          capture_output=True, text=True, timeout=120)
    log = done.stdout + done.stderr
    assert "broken.service:2: Unknown key" in log, f"verify checks nothing here: {log}"
    ours = [line for line in log.splitlines() if "p3dx-web.service" in line]
    assert ours == [], ours
