"""A board that stops answering is reported after its first missed answer, not the stall's three."""

from __future__ import annotations

import threading

from emulator.transport import EmulatorHandle
from tests.reliability.scenarios import to_run
from tests.web.conftest import controller_of, running_client, server_settings, wait_for


def test_the_state_says_not_answering_after_the_first_missed_answer(
    pty_board: EmulatorHandle,
) -> None:
    board = pty_board
    with running_client(server_settings(board)) as client:
        to_run(client)
        controller = controller_of(client)
        stats = controller.link.stats
        seen: list[tuple[int, bool, bool]] = []
        """(timeouts, answering, stalled) at every state change the link reports."""
        lock = threading.Lock()
        on_state = controller.on_state

        def recording_on_state() -> None:
            with lock:
                seen.append((stats.timeouts, stats.answering, stats.stalled))
            on_state()

        controller.on_state = recording_on_state  # type: ignore[method-assign]
        timeouts = stats.timeouts
        board.set_faults(drop_rate=1.0)  # deaf and mute
        try:
            wait_for(lambda: client.get("/api/state").json()["link"]["answering"] is False,
                     what="answering: false in /api/state")
            wait_for(lambda: stats.stalled, what="the stall")
        finally:
            board.set_faults(drop_rate=0.0)
        wait_for(lambda: client.get("/api/state").json()["link"]["answering"] is True,
                 what="answering again")
        with lock:
            changes = list(seen)
    first_silent = next(i for i, (_, answering, _) in enumerate(changes) if not answering)
    timeouts_then, _, stalled_then = changes[first_silent]
    assert timeouts_then == timeouts + 1  # told at the first missed answer...
    assert stalled_then is False  # ...well before the stall (three in a row)
    assert any(answering for _, answering, _ in changes[first_silent:])  # and back again
