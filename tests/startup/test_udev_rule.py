"""The udev rule: printed and installed by `p3dx-web udev-rule`, and checked by udev itself.

`udevadm verify` (systemd 254 and later) where there is one; on older udev, `udevadm test`
reads every rules file and names each invalid line, so it runs with the rules directory
replaced (in a private mount namespace) by one holding only our rule — and a broken control
rule that it must report, so that a silent checker cannot pass."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from p3dx_web.startup import udev

REPO = Path(__file__).resolve().parents[2]
CLI = "import sys; from p3dx_web.cli import main; sys.exit(main())"
LINE = re.compile(
    r'^SUBSYSTEM=="tty", ATTRS\{idVendor\}=="0483", ATTRS\{idProduct\}=="(374b|374e|374f|3752|'
    r'3753)", SYMLINK\+="p3dx", GROUP="dialout", MODE="0660", ENV\{ID_MM_DEVICE_IGNORE\}="1"$')


def cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", CLI, *args], capture_output=True, text=True,
                          timeout=60, cwd=REPO, env={**os.environ, "PYTHONPATH": str(REPO)})


def test_the_command_prints_the_rule() -> None:
    done = cli("udev-rule")
    assert done.returncode == 0 and done.stderr == ""
    assert done.stdout == udev.rule_text()
    rules = [line for line in done.stdout.splitlines() if line and not line.startswith("#")]
    assert sorted(LINE.match(line).group(1) for line in rules  # type: ignore[union-attr]
                  ) == ["374b", "374e", "374f", "3752", "3753"]


def test_install_writes_it(tmp_path: Path) -> None:
    target = tmp_path / "rules.d" / "70-p3dx.rules"
    done = cli("udev-rule", "--install", "--to", str(target))
    assert done.returncode == 0, done.stderr
    assert target.read_text() == udev.rule_text()
    assert done.stdout.strip() == f"p3dx-web: wrote {target}"


def test_install_where_it_cannot_write_is_one_line(tmp_path: Path) -> None:
    blocked = tmp_path / "file"
    blocked.write_text("")
    done = cli("udev-rule", "--install", "--to", str(blocked / "70-p3dx.rules"))
    assert done.returncode == 2 and done.stdout == ""
    assert len(done.stderr.strip().splitlines()) == 1 and "cannot write" in done.stderr


def _has_verify(udevadm: str) -> bool:
    probe = subprocess.run([udevadm, "verify", "--help"], capture_output=True, text=True)
    return probe.returncode == 0


def test_udev_accepts_the_rule(tmp_path: Path) -> None:
    udevadm = shutil.which("udevadm")
    if udevadm is None:
        pytest.skip("udevadm is not installed (apt-get install udev): the rule is not checked")
    rule = tmp_path / "70-p3dx.rules"
    rule.write_text(udev.rule_text())
    if _has_verify(udevadm):
        done = subprocess.run([udevadm, "verify", str(rule)], capture_output=True, text=True)
        assert done.returncode == 0, done.stdout + done.stderr
        return
    unshare, device = shutil.which("unshare"), Path("/sys/class/tty/tty0")
    if unshare is None or os.geteuid() != 0 or not device.exists():
        pytest.skip("udevadm has no verify, and udevadm test needs root, unshare and a tty "
                    "device here: the rule is not checked")
    broken = tmp_path / "71-broken.rules"
    broken.write_text('SUBSYSTEM=="tty", BOGUS{x}="1"\n')
    script = (f"mount --bind {tmp_path} /etc/udev/rules.d && "
              f"{udevadm} test --action=add {device}")
    done = subprocess.run([unshare, "-m", "sh", "-c", script], capture_output=True, text=True,
                          timeout=60)
    log = done.stdout + done.stderr
    if "Reading rules file: /etc/udev/rules.d/70-p3dx.rules" not in log:
        pytest.skip(f"udevadm test could not be run on a private rules directory: {log[-300:]}")
    assert "71-broken.rules:1" in log, "udevadm test reports no invalid line: it checks nothing"
    ours = [line for line in log.splitlines() if "70-p3dx.rules:" in line]
    assert ours == [], ours
