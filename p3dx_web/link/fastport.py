"""`FastPort`: the link's reads and writes straight on a POSIX serial port's descriptor.

pyserial's `read` builds a `Timeout` and a `select` over the port and an abort pipe on every
call, and its `write` follows every `os.write` with a `select` for writability even when all
bytes went out (bench/PROFILE.md: most of the link's own per-exchange cost). `FastPort`
keeps what the link relies on — the same read and write timeouts, `in_waiting`, and a
disconnected device raising `SerialException` (readable but no data) — with one persistent
`poll` object and no extra system calls. Only a plain `serial.Serial` on POSIX is wrapped;
URL handlers (`socket://`, `loop://`, `spy://`, ...) and other platforms pass through as is.
"""

from __future__ import annotations

import fcntl
import os
import select
import struct
import termios
import time
from typing import Any

import serial

_TIOCINQ = getattr(termios, "FIONREAD", 0x541B)
_ZERO = struct.pack("I", 0)
_READABLE = select.POLLIN | select.POLLPRI
_FAILED = select.POLLERR | select.POLLNVAL


def wrap(port: Any) -> Any:
    """A FastPort over port if it is a plain open POSIX `serial.Serial`, else port itself."""
    posix_serial = getattr(serial, "serialposix", None)
    if (posix_serial is None or type(port) is not posix_serial.Serial or not port.is_open
            or not isinstance(getattr(port, "fd", None), int)):
        return port
    return FastPort(port)


class FastPort:
    """The subset of pyserial's port the link uses: read, write, in_waiting, close."""

    def __init__(self, port: serial.Serial) -> None:
        self.serial = port
        self._fd: int = port.fd
        self._timeout = port.timeout
        self._write_timeout = port.write_timeout
        self._in = select.poll()
        self._in.register(self._fd, _READABLE)
        self._out = select.poll()
        self._out.register(self._fd, select.POLLOUT)

    @property
    def in_waiting(self) -> int:
        """Bytes in the input buffer now."""
        count: int = struct.unpack("I", fcntl.ioctl(self._fd, _TIOCINQ, _ZERO))[0]
        return count

    def read(self, size: int = 1) -> bytes:
        """Up to size bytes: whatever came before the read timeout (pyserial's contract)."""
        fd, poll, timeout = self._fd, self._in.poll, self._timeout
        deadline = None if timeout is None else time.monotonic() + timeout
        wait_ms: float | None = None if timeout is None else timeout * 1e3
        data = b""
        while len(data) < size:
            events = poll(wait_ms)
            if not events:
                break  # the timeout
            if events[0][1] & _FAILED:
                raise serial.SerialException("read failed: the port reports an error")
            try:
                chunk = os.read(fd, size - len(data))
            except BlockingIOError:
                chunk = None
            except OSError as exc:
                raise serial.SerialException(f"read failed: {exc}") from exc
            if chunk == b"":
                raise serial.SerialException(
                    "device reports readiness to read but returned no data "
                    "(device disconnected or multiple access on port?)")
            if chunk:
                data += chunk
            if deadline is not None:
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                wait_ms = left * 1e3
        return data

    def write(self, data: bytes) -> int:
        """Write all of data; `SerialTimeoutException` if it cannot within the write timeout."""
        fd = self._fd
        try:
            sent = os.write(fd, data)
        except BlockingIOError:
            sent = 0
        except OSError as exc:
            raise serial.SerialException(f"write failed: {exc}") from exc
        total = len(data)
        if sent == total:
            return sent
        timeout = self._write_timeout
        deadline = None if timeout is None else time.monotonic() + timeout
        view = memoryview(data)
        while sent < total:
            left = None if deadline is None else deadline - time.monotonic()
            if left is not None and (left <= 0 or not self._out.poll(left * 1e3)):
                raise serial.SerialTimeoutException("Write timeout")
            if left is None:
                self._out.poll(None)
            try:
                sent += os.write(fd, view[sent:])
            except BlockingIOError:
                continue
            except OSError as exc:
                raise serial.SerialException(f"write failed: {exc}") from exc
        return total

    def close(self) -> None:
        """Close the underlying port."""
        self.serial.close()
