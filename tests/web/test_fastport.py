"""`fastport` keeps pyserial's contract on a real pty: timeouts, partial reads, hang-up errors."""

from __future__ import annotations

import contextlib
import os
import threading
import time
from collections.abc import Iterator

import pytest
import serial

from p3dx_web.link import fastport

pytestmark = pytest.mark.skipif(os.name != "posix", reason="fastport is for POSIX ports only")


@pytest.fixture
def pty_pair() -> Iterator[tuple[int, serial.Serial]]:
    """(master fd, the slave opened by pyserial as the link opens it)."""
    master, slave = os.openpty()
    port = serial.serial_for_url(os.ttyname(slave), baudrate=115200, timeout=0.05,
                                 write_timeout=1.0)
    os.close(slave)
    yield master, port
    port.close()
    with contextlib.suppress(OSError):  # unless the test closed it
        os.close(master)


def test_only_a_plain_posix_serial_is_wrapped(pty_pair: tuple[int, serial.Serial]) -> None:
    _, port = pty_pair
    assert isinstance(fastport.wrap(port), fastport.FastPort)
    # A URL handler, and one that subclasses the POSIX port (its logging must stay).
    for url in ("loop://", f"spy://{port.port}?file={os.devnull}"):
        other = serial.serial_for_url(url, timeout=0.01)
        try:
            assert fastport.wrap(other) is other
        finally:
            other.close()


def test_read_returns_what_came_before_the_timeout_and_write_sends_all(
    pty_pair: tuple[int, serial.Serial],
) -> None:
    master, port = pty_pair
    fast = fastport.wrap(port)
    start = time.monotonic()
    assert fast.read(41) == b""
    assert time.monotonic() - start >= 0.05 * 0.9
    os.write(master, b"abc")
    time.sleep(0.02)
    assert fast.in_waiting == 3
    assert fast.read(41) == b"abc"  # partial: what came before the timeout
    os.write(master, bytes(range(41)) + b"rest")
    assert fast.read(41) == bytes(range(41))  # never more than asked
    assert fast.read(4) == b"rest"
    # Bytes arriving in pieces are collected until size or the timeout.
    writer = threading.Timer(0.01, lambda: os.write(master, b"later"))
    writer.start()
    os.write(master, b"now-")
    assert fast.read(9) == b"now-later"
    writer.join()
    payload = bytes(range(256)) * 40  # more than a pty buffers: written in several goes
    got = bytearray()

    def drain() -> None:
        while len(got) < len(payload):
            got.extend(os.read(master, 65536))

    reader = threading.Thread(target=drain)
    reader.start()
    assert fast.write(payload) == len(payload)
    reader.join(timeout=10)
    assert bytes(got) == payload


def test_a_hung_up_line_raises_like_pyserial(pty_pair: tuple[int, serial.Serial]) -> None:
    master, port = pty_pair
    fast = fastport.wrap(port)
    os.close(master)
    with pytest.raises(serial.SerialException):
        fast.read(41)
