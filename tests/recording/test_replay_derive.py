"""Replay's pairing of raw frames into exchanges, as the link paired them."""

from __future__ import annotations

import pytest

pytest.importorskip("mcap", reason="the record extra is not installed")

from p3dx_web.link.wire import FILLER
from p3dx_web.recording.replay import derive
from protocol import Response, Result, RunGetStatus, RunSetVelocity, encode

STATUS = encode(RunGetStatus())
OK = Response(result=Result.Ok, ticks_left=7)
UART = Response(result=Result.Error_UART_Crc)


def test_a_late_answer_is_no_answer() -> None:
    wire = [(1.0, "tx", STATUS), (1.2, "rx", encode(OK)), (1.21, "verdict", b"0"),
            (1.3, "tx", STATUS), (1.31, "rx", encode(OK)), (1.32, "verdict", b"1")]
    [late, good] = derive(wire)
    assert late.answer is None and good.answer == OK and good.stamp == 1.32


def test_a_uart_error_resent_is_one_exchange_with_the_final_answer() -> None:
    velocity = encode(RunSetVelocity(0.5, 0.0))
    wire = [(1.0, "tx", velocity), (1.01, "rx", encode(UART)), (1.02, "tx", velocity),
            (1.03, "rx", encode(OK)), (1.04, "verdict", b"1")]
    [exchange] = derive(wire)
    assert exchange.request == RunSetVelocity(0.5, 0.0) and exchange.answer == OK


def test_what_a_filler_draws_is_dropped_and_split_answers_join() -> None:
    answer = encode(OK)
    wire = [(1.0, "tx", STATUS), (1.01, "rx", answer[:5]), (1.02, "tx", FILLER),
            (1.03, "rx", b"\x07" * 3), (1.04, "tx", STATUS), (1.05, "rx", answer[:20]),
            (1.06, "rx", answer[20:]), (1.07, "verdict", b"1")]
    exchanges = derive(wire)
    assert [e.answer for e in exchanges] == [OK]


def test_without_verdicts_the_first_answer_after_each_request() -> None:
    wire = [(1.0, "tx", STATUS), (1.01, "rx", encode(OK)), (1.1, "tx", STATUS),
            (1.2, "tx", STATUS), (1.21, "rx", encode(OK))]
    assert [e.answer for e in derive(wire)] == [OK, None, OK]
