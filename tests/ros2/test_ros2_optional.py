"""ROS 2 stays optional: no rclpy in the server process, a clear refusal without the extra,
and the node's environment set up in code (library path, RMW, discovery on this host)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import tomllib
from pathlib import Path

from p3dx_web.ros2.environment import library_dirs, node_environment

REPO = Path(__file__).resolve().parents[2]
SERVER_WITHOUT_ROS = textwrap.dedent("""
    import sys
    from fastapi.testclient import TestClient
    from p3dx_web.app import create_app
    from p3dx_web.core.settings import Settings
    import p3dx_web.cli, p3dx_web.ros2.bridge, p3dx_web.ros2.environment  # server side only
    with TestClient(create_app(Settings(demo=True, viser=False, foxglove=False))) as client:
        assert client.get("/api/health").json()["status"] == "ok"
    print(sorted(m for m in sys.modules if m.split(".")[0] in ("rclpy", "rcl_interfaces")))
""")

WITHOUT_THE_EXTRA = textwrap.dedent("""
    import importlib.abc, sys
    class NoRos(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] == "rclpy":
                raise ModuleNotFoundError(name)
            return None
    sys.meta_path.insert(0, NoRos())
    from p3dx_web.cli import main
    sys.exit(main(["--demo", "--ros2", "--no-viser", "--no-foxglove", "--port", "0"]))
""")


def test_the_server_never_imports_rclpy_without_ros2() -> None:
    result = subprocess.run([sys.executable, "-c", SERVER_WITHOUT_ROS], capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "[]"


def test_ros2_without_the_extra_is_refused_with_how_to_install_it() -> None:
    result = subprocess.run([sys.executable, "-c", WITHOUT_THE_EXTRA], capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 2
    assert '.venv/bin/pip install -e ".[ros2]"' in result.stderr


def test_node_environment_defaults_to_local_discovery_and_fast_dds() -> None:
    env = node_environment({"PATH": "/usr/bin"}, domain_id=42)
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert env["RMW_IMPLEMENTATION"] == "rmw_fastrtps_cpp"
    assert env["ROS_DOMAIN_ID"] == "42"
    assert env["PATH"] == "/usr/bin"
    assert env["LD_LIBRARY_PATH"].split(os.pathsep) == library_dirs()
    assert any(d.endswith("ros_rcl.libs") for d in library_dirs())  # the extra is installed


def test_node_environment_keeps_what_the_user_chose() -> None:
    user = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "RMW_IMPLEMENTATION": "rmw_other",
            "ROS_DOMAIN_ID": "7", "LD_LIBRARY_PATH": "/opt/mine"}
    env = node_environment(user)
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"
    assert env["RMW_IMPLEMENTATION"] == "rmw_other"
    assert env["ROS_DOMAIN_ID"] == "7"
    assert env["LD_LIBRARY_PATH"].split(os.pathsep)[-1] == "/opt/mine"


def test_ros_is_an_extra_the_default_install_leaves_out_and_the_tests_pull_in() -> None:
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    assert not [d for d in project["dependencies"] if d.startswith("ros-")]
    assert any(d.startswith("ros-jazzy-rclpy") for d in project["optional-dependencies"]["ros2"])
    assert "p3dx-web[ros2]" in project["optional-dependencies"]["test"]
