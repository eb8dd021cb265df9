"""Silent firmware: deaf and mute line, or a hung board. Counted, stalled, API responsive."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import pytest

from emulator.transport import EmulatorHandle
from tests.reliability.scenarios import logged, to_run, truth_mode
from tests.web.conftest import running_client, server_settings, wait_for


@contextlib.contextmanager
def deaf_and_mute(board: EmulatorHandle) -> Iterator[None]:
    """Every byte lost both ways (a cable with no data lines, a board at the wrong baud rate)."""
    board.set_faults(drop_rate=1.0)
    try:
        yield
    finally:
        board.set_faults(drop_rate=0.0)


@contextlib.contextmanager
def hung(board: EmulatorHandle) -> Iterator[None]:
    """The board hangs: its thread waits on the lock; what the host sends piles up unread."""
    with board.lock:
        yield


def next_state(socket: object, stalled: bool) -> dict[str, object]:
    """Teleop messages until a state whose `stalled` is as asked."""
    while True:
        message = socket.receive_json()  # type: ignore[attr-defined]
        if message.get("type") == "state" and message.get("stalled") is stalled:
            return dict(message)


@pytest.mark.parametrize("silence", [deaf_and_mute, hung], ids=["deaf_and_mute", "hung"])
def test_silent_board_is_stalled_the_api_answers_and_the_link_recovers(
    pty_board: EmulatorHandle, silence: object
) -> None:
    board = pty_board
    with running_client(server_settings(board)) as client, \
            client.websocket_connect("ws://127.0.0.1:8000/ws/teleop") as teleop:
        to_run(client)
        controller, log = logged(client)
        stats = controller.link.stats
        timeouts = stats.timeouts
        with silence(board):  # type: ignore[operator]
            wait_for(lambda: client.get("/api/state").json()["link"]["stalled"],
                     what="stalled in /api/state")
            assert next_state(teleop, stalled=True)["connected"] is True
            stalled_state = client.get("/api/state").json()
            health = [client.get("/api/health").status_code for _ in range(20)]
            # A request that goes to the wire (the board, in Run, would refuse it: no change).
            refused = client.put("/api/config/led", json={
                "voltage_red": 11.5, "voltage_orange": 12.0, "voltage_hysteresis": 0.05,
                "update_period": 200})
        wait_for(lambda: not stats.stalled and controller.mode.value != "unknown",
                 what="the link back from the stall")
        assert next_state(teleop, stalled=False)["mode"] in ("run", "unknown", "emergency")
        wait_for(lambda: controller.mode.value == truth_mode(board), what="mode re-learned")
        # A hung board runs its backlog when it wakes (the request above included); on
        # this firmware Run → Config needs a reset, so the link shows it carries on by driving.
        if truth_mode(board) == "config":
            to_run(client)
        done = client.post("/api/velocity", json={"linear": 0.1, "angular": 0.0})
        wait_for(lambda: board.emulator.setpoints[0] > 0.0, what="the command to arrive")
        link_thread_alive = controller.link._thread.is_alive()
    assert stalled_state["link"]["timeouts"] >= timeouts + 3
    assert stalled_state["link"]["connected"] is True
    assert health == [200] * 20  # nothing deadlocks: the API never waits for the port
    assert refused.status_code == 504
    assert stats.stalls >= 1
    assert done.status_code == 200 and truth_mode(board) == "run"
    assert link_thread_alive
    # Nothing the link accepted was a stale answer to another request: mode requests got
    # mode answers (result only), status requests got status answers.
    for request, answer in [(r, a) for _, r, a in log.answers]:
        if request.type.name.startswith("ModeChange"):
            assert (answer.delta_millis, answer.ticks_left) == (0, 0)
