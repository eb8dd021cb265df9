"""Robot geometry, PID gains and LED thresholds as flat ROS 2 parameter names, and back.

`robot.baseline`, `pid.left.proportional`, `led.update_period`: the API's configuration
fields (firmware names) joined by dots. Pure: used by the node and by the server.
"""

from __future__ import annotations

from typing import Any

KINDS = ("robot", "pid", "led")


def flatten(kind: str, values: dict[str, Any]) -> dict[str, Any]:
    """{"left": {"proportional": 1.0}} of kind "pid" → {"pid.left.proportional": 1.0}."""
    flat: dict[str, Any] = {}
    for key, value in values.items():
        name = f"{kind}.{key}"
        if isinstance(value, dict):
            flat.update(flatten(name, value))
        else:
            flat[name] = value
    return flat


def split(name: str) -> tuple[str, list[str]]:
    """"pid.left.proportional" → ("pid", ["left", "proportional"]); ValueError if not ours."""
    kind, _, rest = name.partition(".")
    if kind not in KINDS or not rest:
        raise ValueError(f"{name!r} is not a configuration parameter")
    return kind, rest.split(".")


def nest(kind: str, flat: dict[str, Any]) -> dict[str, Any]:
    """The inverse of `flatten` for one kind's parameters."""
    nested: dict[str, Any] = {}
    for name, value in flat.items():
        found, path = split(name)
        if found != kind:
            continue
        node = nested
        for key in path[:-1]:
            node = node.setdefault(key, {})
        node[path[-1]] = value
    return nested
