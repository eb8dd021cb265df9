"""Packaging: a non-editable wheel of this tree holds every package, the static files and both
console scripts, and installs into a bare directory that works from outside the repository.

This checks the product, not the code: a wheel that forgets `static/` is a broken product even
when every other test passes. The tree is copied without `.git` first, like a source archive,
so the version cannot come from git metadata either.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("protocol", "emulator", "p3dx_web")
SCRIPTS = {"p3dx-web": "p3dx_web.cli:main", "p3dx-emulator": "emulator.cli:main"}
RUNTIME_DEPENDENCIES = ("fastapi", "uvicorn", "pyserial", "viser", "numpy", "mcap",
                        "foxglove-sdk", "segno")
NOT_SOURCE = shutil.ignore_patterns(
    ".git", ".venv", "__pycache__", "*.pyc", ".*_cache", ".hypothesis", "build", "dist", "out"
)


@dataclass(frozen=True)
class Installed:
    """A built wheel, and the directory it was installed into with `pip install --target`."""

    wheel: Path
    target: Path
    outside: Path


def run(args: list[str | Path], cwd: Path, env: dict[str, str] | None = None) -> str:
    """Run a command to completion; fail the test with its output if it exits non-zero."""
    done = subprocess.run(
        [str(a) for a in args], cwd=cwd, env=env, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, f"{args} exited {done.returncode}:\n{done.stdout}\n{done.stderr}"
    return done.stdout


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Installed]:
    """Copy the tree (no .git), build its wheel non-editably, install it into a bare target."""
    root = tmp_path_factory.mktemp("packaging")
    source, dist, target, outside = root / "src", root / "dist", root / "site", root / "elsewhere"
    shutil.copytree(REPO, source, ignore=NOT_SOURCE)
    outside.mkdir()
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "--no-input"]
    run([*pip, "wheel", "-q", "--no-deps", "--no-build-isolation", "-w", dist, source], cwd=root)
    (wheel,) = dist.glob("p3dx_web-*.whl")
    run([*pip, "install", "-q", "--no-deps", "--no-index", "--target", target, wheel], cwd=root)
    yield Installed(wheel, target, outside)


def test_wheel_holds_the_packages_static_files_and_type_markers(installed: Installed) -> None:
    """Every package with its py.typed, and every file of static/ under p3dx_web/static/."""
    names = set(zipfile.ZipFile(installed.wheel).namelist())
    for package in PACKAGES:
        assert f"{package}/__init__.py" in names
        assert f"{package}/py.typed" in names
    assert "protocol/framer.py" in names and "protocol/batch.py" in names
    assert "p3dx_web/static/index.html" in names
    for path in (REPO / "static").rglob("*"):
        if path.is_file():
            assert f"p3dx_web/static/{path.relative_to(REPO / 'static').as_posix()}" in names
    assert not {n for n in names if n.startswith(("tests/", "static/", "bench/"))}


def test_wheel_metadata_names_the_scripts_version_and_dependencies(installed: Installed) -> None:
    """Both console scripts, the fixed version, and the runtime dependencies the project uses."""
    with zipfile.ZipFile(installed.wheel) as wheel:
        info = next(n for n in wheel.namelist() if n.endswith(".dist-info/METADATA"))
        metadata = wheel.read(info).decode()
        entry_points = wheel.read(info.replace("METADATA", "entry_points.txt")).decode()
    assert "Name: p3dx-web" in metadata
    assert "Version: 0.1.0" in metadata
    requires = [line for line in metadata.splitlines() if line.startswith("Requires-Dist:")]
    for dependency in RUNTIME_DEPENDENCIES:
        assert any(dependency in line for line in requires), dependency
    for script, target in SCRIPTS.items():
        assert f"{script} = {target}" in entry_points


def test_installed_packages_import_from_the_target_outside_the_repo(installed: Installed) -> None:
    """With site disabled (so the venv's editable path is out of the way), every package and
    the static page come from the target directory, not from this checkout."""
    probe = (
        "import importlib, importlib.resources, json\n"
        f"mods = {{p: importlib.import_module(p).__file__ for p in {PACKAGES!r}}}\n"
        "page = importlib.resources.files('p3dx_web') / 'static' / 'index.html'\n"
        "print(json.dumps({'mods': mods, 'page': str(page), 'ok': page.is_file()}))\n"
    )
    dependencies = sysconfig.get_paths()["purelib"]  # on the path, but its .pth files are not run
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(installed.target), dependencies])}
    out = run([sys.executable, "-S", "-c", probe], cwd=installed.outside, env=env)
    found = json.loads(out)
    assert found["ok"], found
    for path in [*found["mods"].values(), found["page"]]:
        assert Path(path).is_relative_to(installed.target), path


@pytest.mark.parametrize("script", list(SCRIPTS))
def test_console_script_help_exits_zero(installed: Installed, script: str) -> None:
    """The installed entry points run `--help` from outside the repo and exit 0."""
    env = {**os.environ, "PYTHONPATH": str(installed.target)}
    out = run([installed.target / "bin" / script, "--help"], cwd=installed.outside, env=env)
    assert f"usage: {script}" in out


def test_import_protocol_from_the_install(installed: Installed) -> None:
    """`python -c "import protocol"` works from the install and the decoder round-trips."""
    env = {**os.environ, "PYTHONPATH": str(installed.target)}
    code = (
        "import protocol\n"
        "m = protocol.RunSetVelocity(0.5, 0.25)\n"
        "assert protocol.decode(protocol.encode(m)) == m\n"
        "print(protocol.__file__)\n"
    )
    out = run([sys.executable, "-c", code], cwd=installed.outside, env=env)
    assert Path(out.strip()).is_relative_to(installed.target)
