"""Ctrl-C at any moment of a real `p3dx-web --demo` start-up is one line and exit 0.

Each moment is found by watching the process (its memory map, its open files, its output),
not by a fixed delay; then SIGINT, and the test waits for the process to end."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
from collections.abc import Callable
from pathlib import Path

import pytest

from p3dx_web.cli import STOPPED
from p3dx_web.ros2.environment import available as ros2_available
from tests.waiting import wait_for

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]
SCRIPT = Path(sys.executable).with_name("p3dx-web")
DEMO = ["--demo", "--port", "0", "--viser-port", "0", "--foxglove-port", "0"]


class Run:
    """A real server process with its output collected as it comes."""

    def __init__(self, *args: str) -> None:
        command = [str(SCRIPT)] if SCRIPT.exists() else [
            sys.executable, "-c", "import sys; from p3dx_web.cli import main; sys.exit(main())"]
        self.process = subprocess.Popen(
            [*command, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            cwd=REPO, env={**os.environ, "PYTHONPATH": str(REPO), "PYTHONUNBUFFERED": "1",
                 "P3DX_FOXGLOVE": "true"})
        self.out: list[str] = []
        self.err: list[str] = []
        self._readers = [threading.Thread(target=self._read, args=(stream, into), daemon=True)
                         for stream, into in ((self.process.stdout, self.out),
                                              (self.process.stderr, self.err))]
        for reader in self._readers:
            reader.start()

    @staticmethod
    def _read(stream: object, into: list[str]) -> None:
        for line in stream:  # type: ignore[attr-defined]
            into.append(line)

    def proc(self, name: str) -> str:
        try:
            return (Path("/proc") / str(self.process.pid) / name).read_text()
        except OSError:
            return ""

    def open_files(self, *, above_stdio: bool = False) -> list[str]:
        fds = Path("/proc") / str(self.process.pid) / "fd"
        found = []
        try:
            for fd in fds.iterdir():
                if above_stdio and int(fd.name) <= 2:
                    continue  # a terminal the test itself runs in is not the board's pty
                try:
                    found.append(os.readlink(fd))
                except OSError:
                    continue
        except OSError:
            pass
        return found

    def interrupt_and_wait(self) -> tuple[int, str, str]:
        self.process.send_signal(signal.SIGINT)
        code = self.process.wait(timeout=60)
        for reader in self._readers:
            reader.join(timeout=10)
        return code, "".join(self.out), "".join(self.err)


MOMENTS: dict[str, Callable[[Run], bool]] = {
    "importing the server": lambda run: "pydantic_core" in run.proc("maps"),
    # the demo's board runs in a child process: the server opens its pty like a serial port
    "the board's pty is open": lambda run: any(
        path.startswith("/dev/pts/") for path in run.open_files(above_stdio=True)),
    "the link is up": lambda run: any("link up" in line for line in run.err),
    "the ready line is out": lambda run: any("dashboard at" in line for line in run.out),
}


def assert_one_clean_line(code: int, out: str, err: str) -> None:
    assert code == 0, (code, out, err)
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    assert "IndexError" not in err and "ERROR" not in err, err
    assert err.count(STOPPED) == 1, err
    assert err.rstrip().endswith(STOPPED), err


@pytest.mark.parametrize("moment", list(MOMENTS))
def test_ctrl_c_during_start_up_is_one_line(moment: str) -> None:
    run = Run(*DEMO)
    try:
        wait_for(lambda: MOMENTS[moment](run) or run.process.poll() is not None,
                 timeout=60.0, what=moment, interval=0.002)
        assert run.process.poll() is None, ("ended before the moment", run.out, run.err)
        assert_one_clean_line(*run.interrupt_and_wait())
    finally:
        if run.process.poll() is None:
            run.process.kill()
            run.process.wait()


@pytest.mark.skipif(not ros2_available(), reason="the ros2 extra is not installed")
def test_ctrl_c_with_ros2_does_not_report_the_node_as_failed() -> None:
    run = Run(*DEMO, "--ros2")
    try:
        wait_for(lambda: any("dashboard at" in line for line in run.out)
                 or run.process.poll() is not None, timeout=90.0, what="the ready line")
        code, out, err = run.interrupt_and_wait()
        assert "the ROS 2 node exited" not in err, err
        assert_one_clean_line(code, out, err)
    finally:
        if run.process.poll() is None:
            run.process.kill()
            run.process.wait()
