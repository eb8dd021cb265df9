"""The udev rule for the board: a stable /dev/p3dx, group dialout, and ModemManager kept away.

ModemManager probes every new `ttyACM` device by writing AT commands into it; on the robot
those bytes land in the board's 41-byte receive window and misalign it. The rule marks the
board's port `ID_MM_DEVICE_IGNORE`, names it `/dev/p3dx` (keyed on the USB id) and gives it
to group `dialout`, mode 0660.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

from p3dx_web.link.ports import ST_LINK_PRODUCTS, ST_VENDOR

RULES_PATH = Path("/etc/udev/rules.d/70-p3dx.rules")
"""Before ModemManager's own rules (77-, 80-), which read ID_MM_DEVICE_IGNORE."""
DEVICE_NAME = "p3dx"


def rule_text() -> str:
    """The rules file, one line per ST-LINK product id."""
    lines = [
        "# p3dx-web: the Pioneer-3DX's NUCLEO-F767ZI (its ST-LINK's virtual COM port).",
        f"# /dev/{DEVICE_NAME} whatever ttyACM number it gets, group dialout, mode 0660, and",
        "# ModemManager does not probe it (its AT commands would misalign the board).",
        f"# Install: sudo .venv/bin/p3dx-web udev-rule --install   (writes {RULES_PATH})",
    ]
    for product in ST_LINK_PRODUCTS:
        lines.append(
            f'SUBSYSTEM=="tty", ATTRS{{idVendor}}=="{ST_VENDOR:04x}", '
            f'ATTRS{{idProduct}}=="{product:04x}", SYMLINK+="{DEVICE_NAME}", '
            'GROUP="dialout", MODE="0660", ENV{ID_MM_DEVICE_IGNORE}="1"')
    return "\n".join(lines) + "\n"


class InstallError(RuntimeError):
    """The rule could not be installed (one line: why, and what to run instead)."""


def install(path: Path = RULES_PATH) -> list[str]:
    """Write the rule to path; at the system path also reload udev and re-trigger ttys.

    Returns what was done, one line each."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(rule_text())
    except PermissionError:
        raise InstallError(f"cannot write {path}: permission denied; run it as root "
                           "(sudo .venv/bin/p3dx-web udev-rule --install)") from None
    except OSError as exc:
        raise InstallError(f"cannot write {path}: {exc.strerror or exc}") from None
    done = [f"wrote {path}"]
    if path != RULES_PATH:
        return done
    udevadm = shutil.which("udevadm")
    if udevadm is None:
        return [*done, "udevadm is not here: unplug and plug the board in again"]
    for step in (["control", "--reload-rules"],
                 ["trigger", "--action=add", "--subsystem-match=tty"]):
        result = subprocess.run([udevadm, *step], capture_output=True, text=True, check=False)
        if result.returncode != 0:
            return [*done, f"udevadm {' '.join(step)} failed ({result.stderr.strip()}): "
                           "unplug and plug the board in again"]
    return [*done, f"udev reloaded: the board is /dev/{DEVICE_NAME} (unplug and plug it in "
                   "again if it is not)"]


def is_root() -> bool:
    """Whether this process may write the system's rules."""
    return os.geteuid() == 0
