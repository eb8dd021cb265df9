"""`FramedPort`: one request → one answer over an open pyserial port (used by one thread).

Errors (whose fault): `LinkError` → `LinkClosed` (the port is down or not there: local,
HTTP 503) and `LinkTimeout` (the board did not answer in time: remote, HTTP 504).

A request that draws no answer within the timeout is counted and late bytes are drained
for one more timeout. A lost byte leaves the board's 41-byte receive window misaligned: the
first sign is a timeout, then every request is answered Error_UART_Crc (protocol.md,
"Misalignment"). So two CRC-error answers in a row — never a timeout alone, which may just
be a slow answer — trigger realignment: single filler bytes until one draws an answer.
An answer with a UART error (4–10) means the firmware did nothing, so the request is sent
again (at most `UART_RETRIES` times). Unsolicited fault frames (Error_FaultPinTriggered)
are counted and never taken as answers.
"""

from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass

import serial

from protocol import FRAME_SIZE, FrameReader, MessageType, Request, Response, Result, encode

FILLER = b"\x00"
MAX_FILLERS = 41
RTT_SMOOTHING = 0.1
UART_RETRIES = 2
UART_ERRORS = frozenset(range(int(Result.Error_UART_Crc), int(Result.Error_UART_Overrun) + 1))


class LinkError(Exception):
    """The link could not carry a request."""


class LinkClosed(LinkError):
    """The serial port is not open (unplugged, not there yet, or the server is stopping)."""


class LinkTimeout(LinkError):
    """The board sent no answer within the transaction timeout."""


@dataclass
class LinkStats:
    """Counters of the link since start-up; rtt_ms is an EWMA of answered transactions."""

    tx_frames: int = 0
    rx_frames: int = 0
    crc_errors: int = 0
    timeouts: int = 0
    resyncs: int = 0
    realigns: int = 0
    faults: int = 0
    reconnects: int = 0
    rtt_ms: float | None = None


class FramedPort:
    """An open port plus the host-side framer; `transact` raises serial errors to the caller."""

    def __init__(self, port: serial.SerialBase, *, crc: bool, timeout: float,
                 stats: LinkStats) -> None:
        self.port = port
        self._crc = crc
        self._timeout = timeout
        self.stats = stats
        self._reader = FrameReader()
        self._crc_streak = 0
        self._reader_crc_base = stats.crc_errors
        self._reader_resync_base = stats.resyncs

    def close(self) -> None:
        """Close the port, ignoring errors of a port that is already gone."""
        with contextlib.suppress(serial.SerialException, OSError):
            self.port.close()

    def transact(self, request: Request) -> Response | None:
        """Send request, return its answer (re-sent after UART errors), None after a timeout."""
        answer = self._transact_once(request)
        for _ in range(UART_RETRIES):
            if answer is None or int(answer.result) not in UART_ERRORS:
                break
            answer = self._transact_once(request)
        return answer

    def _transact_once(self, request: Request) -> Response | None:
        port = self.port
        if port.in_waiting:
            self._absorb(port.read(port.in_waiting))
        port.write(encode(request, crc=self._crc))
        self.stats.tx_frames += 1
        sent = time.monotonic()
        answer = self._await_answer(sent + self._timeout)
        if answer is None:
            self.stats.timeouts += 1
            self._drain()
            return None
        rtt = (time.monotonic() - sent) * 1000.0
        previous = self.stats.rtt_ms
        self.stats.rtt_ms = rtt if previous is None else (
            (1 - RTT_SMOOTHING) * previous + RTT_SMOOTHING * rtt)
        if int(answer.result) == Result.Error_UART_Crc:
            self._crc_streak += 1
            if self._crc_streak >= 2:
                self._crc_streak = 0
                self._realign()
        else:
            self._crc_streak = 0
        return answer

    def _await_answer(self, deadline: float) -> Response | None:
        while True:
            data = self.port.read(max(1, FRAME_SIZE - self._reader.pending))
            for message in self._absorb(data):
                return message
            if time.monotonic() >= deadline:
                return None

    def _absorb(self, data: bytes) -> list[Response]:
        """Feed bytes to the framer; count; set unsolicited fault frames aside."""
        if not data:
            return []
        answers: list[Response] = []
        for message in self._reader.feed(data):
            assert isinstance(message, Response)
            self.stats.rx_frames += 1
            fault = message.result == Result.Error_FaultPinTriggered
            if fault and message.type is MessageType.Response:
                self.stats.faults += 1
                continue
            answers.append(message)
        self.stats.crc_errors = self._reader_crc_base + self._reader.crc_errors
        self.stats.resyncs = self._reader_resync_base + self._reader.resyncs
        return answers

    def _drain(self) -> None:
        """Wait one timeout for late bytes, then drop whatever is buffered."""
        time.sleep(self._timeout)
        if self.port.in_waiting:
            self._absorb(self.port.read(self.port.in_waiting))
        self._reader.clear()

    def _realign(self) -> None:
        """Send single filler bytes until one draws an answer: the board's window is aligned."""
        self.stats.realigns += 1
        port = self.port
        for _ in range(MAX_FILLERS):
            port.write(FILLER)
            deadline = time.monotonic() + self._timeout
            while time.monotonic() < deadline:
                if port.read(max(1, port.in_waiting)):
                    time.sleep(self._timeout / 2)
                    if port.in_waiting:
                        port.read(port.in_waiting)
                    self._reader.clear()
                    return
