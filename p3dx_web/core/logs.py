"""Terminal logging: the CLI's setup, OS reasons for port failures, and a limit on repeats."""

from __future__ import annotations

import errno
import logging
import os
import re
import sys
import time

LOG_FORMAT = "%(asctime)s %(levelname)-7s %(name)s: %(message)s"
REPEAT_INTERVAL = 30.0
"""s: the same message (same key) is logged at most once per this interval."""
_ERRNO_IN_TEXT = re.compile(r"\[Errno (\d+)\]")


def configure_logging(level: int | str = logging.INFO) -> None:
    """Send p3dx_web's log records to stderr with time and level (idempotent)."""
    logger = logging.getLogger("p3dx_web")
    logger.setLevel(level)
    if not any(getattr(h, "_p3dx", False) for h in logger.handlers):
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter(LOG_FORMAT, datefmt="%H:%M:%S"))
        handler._p3dx = True  # type: ignore[attr-defined]
        logger.addHandler(handler)
        logger.propagate = False


def os_reason(exc: BaseException) -> str:
    """What the OS said, in words a user can act on (the dialout hint for EACCES)."""
    reason = getattr(exc, "reason", None)
    if isinstance(reason, str):
        return reason  # already one line in the user's words (link/ports.py)
    code = getattr(exc, "errno", None)
    if not isinstance(code, int):
        match = _ERRNO_IN_TEXT.search(str(exc))
        code = int(match.group(1)) if match else None
    if code == errno.EACCES:
        return ("permission denied: add yourself to the dialout group "
                "(`sudo usermod -aG dialout $USER`), then log in again")
    if code in (errno.EBUSY, errno.EWOULDBLOCK):
        return "the port is in use by another program"
    if code is not None:
        return os.strerror(code)
    return str(exc) or type(exc).__name__


class RepeatLimiter:
    """Log a message, then the same key again only after `interval` s (with a repeat count)."""

    def __init__(self, logger: logging.Logger, interval: float = REPEAT_INTERVAL) -> None:
        self.logger = logger
        self.interval = interval
        self._last: dict[str, tuple[float, int]] = {}

    def log(self, level: int, key: str, message: str, *args: object) -> None:
        """Emit now unless key was logged less than interval s ago (then count it)."""
        now = time.monotonic()
        last = self._last.get(key)
        if last is not None and now - last[0] < self.interval:
            self._last[key] = (last[0], last[1] + 1)
            return
        repeats = last[1] if last is not None else 0
        if repeats:
            message += f" (and {repeats} more like it in the last {self.interval:g} s)"
        self._last[key] = (now, 0)
        self.logger.log(level, message, *args)

    def forget(self, key: str) -> None:
        """The condition behind key ended: the next one is logged at once."""
        self._last.pop(key, None)
