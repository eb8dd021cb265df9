"""`POST /api/demo/board` against a real `p3dx-web --demo` process: the board's buttons, a
UART error and the battery from outside, refused input, and 404 outside the demo."""

from __future__ import annotations

import subprocess
import time
from collections.abc import Callable
from typing import Any

import httpx
import pytest
from fastapi.testclient import TestClient

from tests.web.test_demo import demo  # noqa: F401  (the fixture: a demo server process)

WAIT_S = 20.0


def post(url: str, body: dict[str, Any]) -> httpx.Response:
    return httpx.post(url + "api/demo/board", json=body, timeout=10.0)


def until(check: Callable[[], Any], what: str) -> Any:
    """Poll check() until it returns something truthy; that value."""
    deadline = time.monotonic() + WAIT_S
    while time.monotonic() < deadline:
        value = check()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def hal_ms(url: str) -> int:
    """The board's HAL clock (ms since its power-up)."""
    return int(post(url, {"action": "dump"}).json()["board"]["hal_ms"])


def motors(url: str) -> list[bool]:
    """Whether each motor driver runs, as the board holds it."""
    return list(post(url, {"action": "dump"}).json()["board"]["motors_enabled"])


@pytest.mark.slow
def test_board_inputs_through_the_demo_server(
    demo: tuple[str, subprocess.Popen[str]],  # noqa: F811
) -> None:
    url, _ = demo
    until(lambda: httpx.get(url + "api/state").json()["mode"] == "config", "the demo in Config")
    refused = [
        {"action": "fault-pin"},
        {"action": "battery"},
        {"action": "battery", "volts": 99.0},
        {"action": "battery", "volts": "12"},
        {"action": "uart-error"},
        {"action": "uart-error", "uart_error": "xx"},
        {"action": "user-press", "volts": 12.0},
        {"action": "dump", "extra": 1},
    ]
    before = post(url, {"action": "dump"}).json()["board"]
    for body in refused:
        answer = post(url, body)
        assert answer.status_code == 422, (body, answer.text)
        assert answer.json()["detail"]
    after = post(url, {"action": "dump"}).json()["board"]
    assert after["battery_volts"] == before["battery_volts"]
    assert after["user_button"] == "up" and after["mode"] == before["mode"] == "config"

    answer = post(url, {"action": "battery", "volts": 11.6})
    assert answer.status_code == 200 and answer.json()["board"]["battery_volts"] == 11.6

    assert httpx.post(url + "api/mode", json={"mode": "run"}).status_code == 200
    # The firmware's debounce counts from its last accepted press, 0 at power-up: a press in
    # the board's first 200 ms is ignored.
    until(lambda: hal_ms(url) > 250, "the board past its first 200 ms")
    # A press while the board answers a poll runs its interrupt once the answer is out, so
    # the state the click returns may not show it yet: wait for the board's own state.
    assert post(url, {"action": "motors-click"}).status_code == 200
    until(lambda: motors(url) == [False, False], "Run's drivers stopped by the button")
    pressed_at = hal_ms(url)
    until(lambda: hal_ms(url) > pressed_at + 250, "past the 200 ms debounce")
    assert post(url, {"action": "motors-click"}).status_code == 200
    until(lambda: motors(url) == [True, True], "the motors back on")

    pressed = post(url, {"action": "user-press"})
    assert pressed.status_code == 200 and pressed.json()["board"]["user_button"] == "down"
    again = post(url, {"action": "user-press"})
    assert again.status_code == 409 and "already down" in again.json()["detail"]
    assert post(url, {"action": "user-release"}).status_code == 200

    # a short press enters Emergency: the server sees it and latches its e-stop
    assert post(url, {"action": "user-short"}).status_code == 200
    state = until(lambda: (s := httpx.get(url + "api/state").json())["emergency"]["latched"]
                  and s, "the server's e-stop after the board's button")
    assert state["emergency"]["source"] == "firmware"
    board = until(lambda: (b := post(url, {"action": "dump"}).json()["board"])["user_button"]
                  == "up" and b, "the short press released")
    assert board["mode"] == "emergency"

    answer = post(url, {"action": "uart-error", "uart_error": "fe"})
    assert answer.status_code == 200
    health = httpx.get(url + "api/health").json()
    assert health["status"] == "ok"


def test_board_is_404_outside_the_demo(client: TestClient) -> None:
    answer = client.post("/api/demo/board", json={"action": "user-press"})
    assert answer.status_code == 404 and "demo" in answer.json()["detail"]
