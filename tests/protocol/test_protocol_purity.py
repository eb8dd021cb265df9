"""protocol/ is sans-I/O: the standard library only, numpy only through protocol.batch."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

import protocol

PACKAGE_DIR = Path(protocol.__file__).parent
FORBIDDEN = {"asyncio", "serial", "fastapi", "starlette", "uvicorn", "viser", "socket", "numpy"}
PROBE = """
import json, sys
before = set(sys.modules)
import {module}
print(json.dumps(sorted({{name.partition(".")[0] for name in set(sys.modules) - before}})))
"""


def new_top_level_modules(module: str) -> set[str]:
    """Top-level modules that importing module pulls in, measured in a fresh interpreter."""
    result = subprocess.run(
        [sys.executable, "-c", PROBE.format(module=module)],
        cwd=PACKAGE_DIR.parent,
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    )
    return set(json.loads(result.stdout))


def test_importing_protocol_loads_only_the_standard_library() -> None:
    """`import protocol` adds nothing outside sys.stdlib_module_names, and no I/O module."""
    loaded = new_top_level_modules("protocol")
    assert "protocol" in loaded
    assert loaded - {"protocol"} <= set(sys.stdlib_module_names), loaded
    assert not loaded & FORBIDDEN


def test_protocol_batch_adds_only_numpy() -> None:
    """The batch decoder may bring numpy, and nothing else from outside the standard library."""
    loaded = new_top_level_modules("protocol.batch")
    assert "numpy" in loaded
    assert loaded - {"protocol", "numpy"} <= set(sys.stdlib_module_names), loaded
    assert not loaded & (FORBIDDEN - {"numpy"})


@pytest.mark.parametrize("path", sorted(PACKAGE_DIR.glob("*.py")), ids=lambda p: p.name)
def test_every_source_file_imports_only_stdlib_or_its_own_package(path: Path) -> None:
    """Static check of each module's import statements (numpy allowed in batch.py alone)."""
    allowed = set(sys.stdlib_module_names) | ({"numpy"} if path.name == "batch.py" else set())
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            names = [node.module or ""]
        else:
            continue
        for name in names:
            assert name.partition(".")[0] in allowed | {"__future__"}, f"{path.name}: {name}"


def test_package_ships_py_typed() -> None:
    """Type checkers may trust the package's hints."""
    assert (PACKAGE_DIR / "py.typed").is_file()
