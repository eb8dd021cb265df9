"""Where the server listens: busy ports found before starting, and the addresses to print.

A port in use is one plain line naming the port and the flag that changes it (exit 2), not a
traceback; on a wildcard host the ready line names addresses other machines can reach.
"""

from __future__ import annotations

import contextlib
import socket
import struct
import sys
from pathlib import Path

WILDCARD_HOSTS = ("0.0.0.0", "::", "")
SIOCGIFADDR = 0x8915
"""Linux ioctl: an interface's IPv4 address."""


class PortInUse(Exception):
    """A port the server needs is taken by another program (the message says which flag)."""

    def __init__(self, host: str, port: int, flag: str) -> None:
        super().__init__(f"port {port} on {host or '*'} is already in use (another p3dx-web?); "
                         f"choose another with {flag} PORT")
        self.port = port
        self.flag = flag


def check_port_free(host: str, port: int, flag: str) -> None:
    """Raise PortInUse unless host:port can be listened on now (port 0 always can)."""
    if port == 0:
        return
    try:
        infos = socket.getaddrinfo(host or None, port, type=socket.SOCK_STREAM,
                                   flags=socket.AI_PASSIVE)
    except socket.gaierror:
        return  # a bad host name is the server's own error to report
    for family, kind, proto, _, address in infos:
        with socket.socket(family, kind, proto) as probe:
            probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as uvicorn does
            if family == socket.AF_INET6:
                with contextlib.suppress(OSError):
                    probe.setsockopt(socket.IPPROTO_IPV6, socket.IPV6_V6ONLY, 1)
            try:
                probe.bind(address)
                probe.listen(1)
            except OSError as exc:
                if exc.errno in (98, 48, 10048):  # EADDRINUSE on Linux, macOS, Windows
                    raise PortInUse(host, port, flag) from None
                return  # another bind problem (no such address): the server reports it


def reachable_hosts(host: str) -> list[str]:
    """Host names for URLs: host itself, or for a wildcard this machine's addresses
    (non-loopback first, loopback last; IPv6 in brackets)."""
    if host not in WILDCARD_HOSTS:
        return [f"[{host}]" if ":" in host else host]
    found = _ipv4_addresses()
    if host == "::":
        found += [f"[{a}]" for a in _ipv6_addresses()]
    outside = [a for a in found if not _is_loopback(a)]
    return [*dict.fromkeys(outside), "127.0.0.1"]


def _is_loopback(address: str) -> bool:
    return address.startswith("127.") or address == "[::1]"


def _ipv4_addresses() -> list[str]:
    """The IPv4 address of every interface (Linux ioctl), else the host name's addresses."""
    found: list[str] = []
    if sys.platform.startswith("linux"):
        import fcntl

        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            for _, name in socket.if_nameindex():
                request = struct.pack("256s", name[:15].encode())
                try:
                    answer = fcntl.ioctl(sock.fileno(), SIOCGIFADDR, request)
                except OSError:
                    continue  # no IPv4 address on this interface
                found.append(socket.inet_ntoa(answer[20:24]))
    if not found:
        with contextlib.suppress(OSError):
            found = [str(info[4][0]) for info in
                     socket.getaddrinfo(socket.gethostname(), None, socket.AF_INET)]
    return found


def _ipv6_addresses() -> list[str]:
    """Global IPv6 addresses from /proc/net/if_inet6 (Linux), link-local ones left out."""
    table = Path("/proc/net/if_inet6")
    if not table.exists():
        return []
    found = []
    for line in table.read_text().splitlines():
        fields = line.split()
        if len(fields) < 4 or fields[3] != "00":  # scope 00: global
            continue
        packed = bytes.fromhex(fields[0])
        found.append(socket.inet_ntop(socket.AF_INET6, packed))
    return found
