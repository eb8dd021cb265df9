"""The two cable ends the emulator can sit behind: a pseudo-terminal and a TCP listener."""

from __future__ import annotations

import contextlib
import os
import socket
import tty
from typing import Protocol


class Endpoint(Protocol):
    """One host-facing port, driven only by the transport thread."""

    url: str

    def fds(self) -> list[int]:
        """File descriptors to wait on for reading (empty while unplugged)."""

    def read(self, fd: int) -> bytes:
        """Bytes from the host that fd has (accepting a connection yields none)."""

    def write(self, data: bytes) -> None:
        """Send bytes to the host; lost if nobody is there or the host is not reading."""

    def unplug(self) -> None:
        """The cable goes away: the host's reads fail or see EOF."""

    def replug(self) -> None:
        """The cable comes back, at the same url where the OS allows it."""


def _pts_index(device: str) -> int:
    """N of /dev/pts/N (-1 for anything else)."""
    tail = device.rsplit("/", 1)[-1]
    return int(tail) if device.startswith("/dev/pts/") and tail.isdigit() else -1


def _openpty_like(wanted: str) -> tuple[int, int]:
    """openpty(), trying for the device wanted again (the kernel hands out the lowest free N).

    A replugged board should come back at the same path. Lower free numbers are held
    until N comes up, then given back; if N is taken (a client still holds the old one
    open), the lowest free pty is used and the url changes.
    """
    target = _pts_index(wanted)
    held: list[tuple[int, int]] = []
    try:
        while True:
            master, slave = os.openpty()
            index = _pts_index(os.ttyname(slave))
            if target < 0 or index >= target or len(held) >= 256:
                if index != target and held:
                    held.append((master, slave))
                    master, slave = held.pop(0)
                return master, slave
            held.append((master, slave))
    finally:
        for fds in held:
            for fd in fds:
                os.close(fd)


class PtyEndpoint:
    """A raw pty; the emulator keeps its own slave fd open so a client can close and reopen."""

    def __init__(self, link: str | None = None) -> None:
        self.link = link
        self.master = -1
        self.slave = -1
        self.device = ""
        self.url = ""
        self.replug()

    def replug(self) -> None:
        """Open a fresh raw pty (the same /dev/pts/N if it is free) and point the link at it."""
        master, slave = _openpty_like(self.device)
        tty.setraw(master)
        tty.setraw(slave)
        os.set_blocking(master, False)
        self.master, self.slave = master, slave
        self.device = os.ttyname(slave)
        if self.link is not None:
            temporary = f"{self.link}.{os.getpid()}.tmp"
            with contextlib.suppress(FileNotFoundError):
                os.unlink(temporary)
            os.symlink(self.device, temporary)
            os.replace(temporary, self.link)
        self.url = self.link or self.device

    def fds(self) -> list[int]:
        """The master end, while plugged in."""
        return [self.master] if self.master >= 0 else []

    def read(self, fd: int) -> bytes:
        """What the host wrote."""
        try:
            return os.read(self.master, 4096)
        except (BlockingIOError, OSError):
            return b""

    def write(self, data: bytes) -> None:
        """Write what fits; the rest is lost, like bytes sent to a host that is not reading."""
        if self.master < 0:
            return
        with contextlib.suppress(BlockingIOError, OSError):
            os.write(self.master, data)

    def unplug(self) -> None:
        """Close both ends and remove the link: the host's fd hangs up."""
        for fd in (self.master, self.slave):
            if fd >= 0:
                os.close(fd)
        self.master = self.slave = -1
        if self.link is not None:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self.link)


class TcpEndpoint:
    """A listener taking one client at a time; a new connection replaces the old one."""

    def __init__(self, host: str, port: int) -> None:
        self.host = host
        self.port = port
        self.listener: socket.socket | None = None
        self.client: socket.socket | None = None
        self.url = ""
        self.replug()

    def replug(self) -> None:
        """Listen again on the same port (the first time: the port asked, 0 = any)."""
        listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            listener.bind((self.host, self.port))
            listener.listen(1)
        except OSError:
            listener.close()
            raise
        listener.setblocking(False)
        self.listener = listener
        self.port = listener.getsockname()[1]
        self.url = f"socket://{self.host}:{self.port}"

    def fds(self) -> list[int]:
        """The listener and the current client."""
        return [s.fileno() for s in (self.listener, self.client) if s is not None]

    def read(self, fd: int) -> bytes:
        """Accept (replacing the old client) or receive; EOF drops the client."""
        if self.listener is not None and fd == self.listener.fileno():
            try:
                client, _ = self.listener.accept()
            except OSError:
                return b""
            self._drop_client()
            client.setblocking(False)
            client.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self.client = client
            return b""
        if self.client is None:
            return b""
        try:
            data = self.client.recv(4096)
        except BlockingIOError:
            return b""
        except OSError:
            data = b""
        if not data:
            self._drop_client()
        return data

    def write(self, data: bytes) -> None:
        """Send what the socket takes now; nothing if no client."""
        if self.client is None:
            return
        try:
            self.client.send(data)
        except BlockingIOError:
            pass
        except OSError:
            self._drop_client()

    def _drop_client(self) -> None:
        """Close the current client, if any."""
        if self.client is not None:
            self.client.close()
            self.client = None

    def unplug(self) -> None:
        """Close the client and the listener."""
        self._drop_client()
        if self.listener is not None:
            self.listener.close()
            self.listener = None
