"""The robot's serial port: found by its USB id, opened by one program only.

The NUCLEO-F767ZI's serial port is the ST-LINK's virtual COM port (USB vendor 0483; product
374B on the ST-LINK/V2-1 of the NUCLEO-144 boards, 374E/374F/3752/3753 on newer ST-LINKs).
`find_boards` picks exactly those among pyserial's `list_ports`; nothing else is ever taken
for the board. `open_port` opens a port exclusively (pyserial's `exclusive=True`: an
`flock` on the device, a pty included), so a second server on the same port is told which
program holds it instead of driving the same robot.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import termios
import tty
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import serial
from serial.tools import list_ports
from serial.tools.list_ports_common import ListPortInfo

ST_VENDOR = 0x0483
ST_LINK_PRODUCTS = (0x374B, 0x374E, 0x374F, 0x3752, 0x3753)
"""ST-LINK/V2-1 (the NUCLEO-144 boards), then the V3 family's virtual COM port ids."""
AUTO = "auto"
"""The `--serial` value that means: the one board found by its USB id."""
LOOKED_FOR = "an ST-LINK virtual COM port (USB id 0483:" + "/".join(
    f"{pid:04X}" for pid in ST_LINK_PRODUCTS) + ")"
DIALOUT_HINT = ("add yourself to the dialout group (`sudo usermod -aG dialout $USER`), "
                "then log in again")
"""The same words as `core.logs.os_reason` for EACCES."""

Comports = Callable[[], Iterable[ListPortInfo]]


class PortProblem(serial.SerialException):
    """A port that cannot be used, with the one line that says why (and what to do)."""

    def __init__(self, code: int | None, reason: str) -> None:
        super().__init__(code, reason)
        self.reason = reason

    def __str__(self) -> str:
        return self.reason


class PortBusy(PortProblem):
    """Another program holds the port."""


class PortDenied(PortProblem):
    """The OS refuses to open the port for this user (EACCES)."""


class NoBoard(PortProblem):
    """`--serial auto` found no board, or several."""


def is_board(port: ListPortInfo) -> bool:
    """True for an ST-LINK virtual COM port (the board's serial port), nothing else."""
    return port.vid == ST_VENDOR and port.pid in ST_LINK_PRODUCTS


def find_boards(comports: Comports = list_ports.comports) -> list[ListPortInfo]:
    """The ports that are the board's, by USB id, sorted by device name."""
    return sorted((p for p in comports() if is_board(p)), key=lambda p: p.device)


def describe(port: ListPortInfo) -> str:
    """One line for a port: device, USB id, product, serial number."""
    usb = f"{port.vid:04X}:{port.pid:04X}" if port.vid is not None and port.pid is not None \
        else "not USB"
    words = [port.device, usb]
    if port.description and port.description != "n/a":
        words.append(port.description)
    if port.serial_number:
        words.append(f"serial {port.serial_number}")
    return "  ".join(words)


def list_lines(comports: Comports = list_ports.comports) -> list[str]:
    """What `p3dx-web --list-ports` prints: every serial port, the board's marked."""
    found = sorted(comports(), key=lambda p: p.device)
    if not found:
        return [f"no serial ports at all (looked for {LOOKED_FOR}; is the board plugged in "
                "and powered?)"]
    lines = [("board  " if is_board(p) else "       ") + describe(p) for p in found]
    if not any(is_board(p) for p in found):
        lines.append(f"none of these is the board (looked for {LOOKED_FOR})")
    return lines


def pick_board(comports: Comports = list_ports.comports) -> str:
    """The one board's device; NoBoard (one line) when there is none or several."""
    boards = find_boards(comports)
    if len(boards) == 1:
        return str(boards[0].device)
    if not boards:
        raise NoBoard(None, f"no robot board found: looked for {LOOKED_FOR} and found none (plug "
                      "it in and power it, add --wait to wait for it, or name the port with "
                      "--serial; `p3dx-web --list-ports` shows what is there)")
    listed = "; ".join(describe(p) for p in boards)
    raise NoBoard(None, f"{len(boards)} robot boards found ({listed}): name one with --serial "
                  "DEVICE")


def holders(device: str, proc: Path = Path("/proc")) -> list[str]:
    """The other programs that have device open, as 'name (pid N)' (those we may see)."""
    try:
        target = os.path.realpath(device)
    except OSError:
        return []
    found: list[str] = []
    for entry in proc.glob("[0-9]*"):
        if entry.name == str(os.getpid()):
            continue
        try:
            links = [os.readlink(fd) for fd in (entry / "fd").iterdir()]
        except OSError:
            continue  # gone, or not ours to look at
        if target in links:
            found.append(f"{_program_name(entry)} (pid {entry.name})")
    return found


def _program_name(entry: Path) -> str:
    try:
        name = (entry / "comm").read_text().strip()
    except OSError:
        return "?"
    return name


def classify(url: str, exc: BaseException) -> BaseException:
    """exc as a PortBusy or PortDenied with its one line when it is one, else exc itself."""
    code = getattr(exc, "errno", None)
    if code in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EBUSY):
        who = holders(url)
        named = f" ({', '.join(who)})" if who else ""
        return PortBusy(code, f"the port {url} is in use by another program{named}: only "
                              "one program may own the robot's serial port; stop it first")
    if code == errno.EACCES:
        return PortDenied(code, f"cannot open {url}: permission denied; {DIALOUT_HINT}")
    return exc


def open_port(url: str, **options: Any) -> Any:
    """serial_for_url(url, exclusive=True, **options); PortBusy/PortDenied with one line."""
    try:
        return serial.serial_for_url(url, exclusive=True, **options)
    except (serial.SerialException, OSError) as exc:
        problem = classify(url, exc)
        if problem is exc:
            raise
        raise problem from exc


def check_free(url: str) -> None:
    """Open the port exclusively once and close it: PortBusy or PortDenied if that fails.

    A port that is not there (yet) passes: the link waits for it."""
    try:
        port = open_port(url)
    except PortProblem:
        raise
    except (serial.SerialException, OSError, ValueError):
        return
    port.close()


def open_counting(url: str, **options: Any) -> tuple[Any, int]:
    """open_port(url, **options), and how many bytes were waiting on it before (dropped).

    Bytes there were not asked for by this server: a prober (ModemManager's AT commands
    drawing answers from the board) or another program was talking to it. pyserial drops
    the input on open, so they are read first, under the same lock."""
    early = _drop_waiting(url) if "://" not in url else 0
    return open_port(url, **options), early


def _drop_waiting(device: str) -> int:
    """Read what waits on device (locked as pyserial locks it), return how many bytes."""
    try:
        fd = os.open(device, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    except OSError:
        return 0  # open_port says why
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return 0  # taken: open_port says by whom
    count = 0
    with contextlib.suppress(termios.error, OSError):
        tty.setraw(fd, termios.TCSANOW)  # canonical would hide a partial line; no flush
    try:
        while True:
            chunk = os.read(fd, 4096)
            if not chunk:
                break
            count += len(chunk)
    except OSError:
        pass  # nothing more (EAGAIN), or not a readable device
    finally:
        os.close(fd)  # the lock goes with it
    return count
