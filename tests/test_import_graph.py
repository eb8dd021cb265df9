"""The server's package follows its data path: no import circles, nothing imports upward.

Layers, lowest first (docs/ARCHITECTURE.md): core → link → safety → odometry → control →
motion → calibration → outputs (scene, recording, foxglove, ros2) and the demo → api (the
HTTP surface over all of them) → the composition root (app, cli, serving). A module may
import its own layer and the layers below; outputs may not import each other. Imports under
`TYPE_CHECKING` are not counted (they never run).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "p3dx_web"

LAYERS: dict[str, int] = {
    "core": 0, "link": 1, "safety": 2, "odometry": 3, "control": 4, "motion": 5,
    "calibration": 6, "scene": 7, "recording": 7, "foxglove": 7, "ros2": 7, "demo": 7,
    "api": 8,
}
ROOT_RANK = 9  # app.py, cli.py, serving.py, __main__.py, __init__.py
OUTPUTS = {"scene", "recording", "foxglove", "ros2"}
# Output-to-output imports that are shared vocabulary, not coupling: Foxglove live shows
# the recording's channels (one encoder per channel, written once).
ALLOWED_SIDEWAYS = {("foxglove", "recording.channels")}
# Upward imports still to be removed (none left: the link is told what to do after an answer
# by its injected supervisor, the safety model). This set may only shrink.
KNOWN_UPWARD: set[tuple[str, str]] = set()


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _type_checking_lines(tree: ast.Module) -> set[int]:
    lines: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for child in node.body:
                lines.update(range(child.lineno, (child.end_lineno or child.lineno) + 1))
    return lines


def imports_of(path: Path, known: set[str]) -> set[str]:
    """The package modules `path` imports at run time (absolute or relative)."""
    tree = ast.parse(path.read_text())
    skip = _type_checking_lines(tree)
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(tree):
        if getattr(node, "lineno", None) in skip:
            continue
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            targets = [f"{module}.{alias.name}" for alias in node.names] + [module]
        else:
            continue
        for target in targets:
            if target in known:
                found.add(target)
    found.discard(name)
    return found


def graph() -> dict[str, set[str]]:
    paths = sorted(PACKAGE.rglob("*.py"))
    known = {module_name(p) for p in paths}
    edges = {module_name(p): imports_of(p, known) for p in paths}
    # `from p3dx_web.x import y` names both the package and the module: keep the deepest
    for source, targets in edges.items():
        edges[source] = {t for t in targets if not any(o.startswith(t + ".") for o in targets)}
    return edges


def layer_of(module: str) -> tuple[str, int]:
    parts = module.split(".")
    if len(parts) >= 2 and parts[1] in LAYERS:
        return parts[1], LAYERS[parts[1]]
    return "root", ROOT_RANK


def test_the_package_has_no_import_circle() -> None:
    edges = graph()
    state: dict[str, int] = {}
    stack: list[str] = []
    circles: list[list[str]] = []

    def visit(node: str) -> None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(edges.get(node, ())):
            if state.get(nxt) == 1:
                circles.append([*stack[stack.index(nxt):], nxt])
            elif nxt not in state:
                visit(nxt)
        stack.pop()
        state[node] = 2

    for node in sorted(edges):
        if node not in state:
            visit(node)
    assert not circles, "import circles:\n" + "\n".join(" → ".join(c) for c in circles)


def test_nothing_imports_upward_or_sideways_between_outputs() -> None:
    bad: list[str] = []
    for source, targets in sorted(graph().items()):
        source_layer, source_rank = layer_of(source)
        for target in sorted(targets):
            target_layer, target_rank = layer_of(target)
            if target_rank > source_rank and (source, target) not in KNOWN_UPWARD:
                bad.append(f"{source} ({source_layer}) imports up: {target} ({target_layer})")
            elif (source_layer in OUTPUTS and target_layer in OUTPUTS
                  and source_layer != target_layer):
                rest = target.split(".", 1)[1].split(".", 1)[1] if target.count(".") > 1 else ""
                if (source_layer, f"{target_layer}.{rest}") not in ALLOWED_SIDEWAYS:
                    bad.append(f"{source} ({source_layer}) imports another output: {target}")
    assert not bad, "\n".join(bad)


def test_the_known_upward_imports_are_still_there() -> None:
    """A removed upward import must leave KNOWN_UPWARD too, so the list cannot go stale."""
    edges = graph()
    stale = {pair for pair in KNOWN_UPWARD if pair[1] not in edges.get(pair[0], set())}
    assert not stale, f"remove from KNOWN_UPWARD: {sorted(stale)}"


@pytest.mark.parametrize("package", ["protocol", "emulator"])
def test_the_server_is_not_imported_by_the_lower_packages(package: str) -> None:
    for path in sorted((ROOT / package).rglob("*.py")):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("p3dx_web"):
                pytest.fail(f"{path.relative_to(ROOT)} imports {node.module}")
