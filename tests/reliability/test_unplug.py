"""Unplug and replug over a pty and over TCP: down fast, 503 while down, back with backoff.

tests/web/test_safety.py already covers the latched e-stop across a reconnect and that a
reset board gets its profile again; these add the timing bounds, the 503s, the backoff and
the exact order of what goes out when the board comes back.
"""

from __future__ import annotations

from emulator.transport import EmulatorHandle
from p3dx_web.control.profile import load_requests
from p3dx_web.safety.hazards import Hazard
from protocol import MessageType, RunSetVelocity, encode
from tests.reliability.scenarios import backoff_attempts_bound, to_run, truth_mode, unplug_replug
from tests.web.conftest import (
    DEMO_PROFILE_PATH,
    controller_of,
    running_client,
    server_settings,
    wait_for,
)

DOWN_WITHIN_S = 1.0 + 2.0
"""The issue's bound (about a second), with a margin for a loaded machine."""


def test_unplugged_board_goes_down_fast_refuses_commands_and_comes_back_zero_first(
    any_board: EmulatorHandle,
) -> None:
    board = any_board
    with running_client(server_settings(board)) as client:
        to_run(client)
        assert client.post("/api/velocity", json={"linear": 0.2, "angular": 0}).status_code == 200
        cycle = unplug_replug(client, board, reset=False)
        print(f"\ndown after {cycle.down_after * 1000:.0f} ms, back {cycle.back_after * 1000:.0f}"
              f" ms after replug, {cycle.open_failures} reopen attempts")
        state = client.get("/api/state").json()
        controller = controller_of(client)
    assert cycle.down_after < DOWN_WITHIN_S
    assert cycle.while_down == {"mode": 503, "velocity": 503, "state": 200}
    assert 1 <= cycle.open_failures <= backoff_attempts_bound(cycle.unplugged_for)
    assert cycle.first_frames[0] == RunSetVelocity(0.0, 0.0)
    assert state["mode"] == "run" == truth_mode(board)
    assert state["link"]["connected"] is True and state["link"]["reconnects"] == 1
    # The command held before the unplug did not come back by itself.
    assert all(isinstance(m, RunSetVelocity) is False or (m.linear, m.angular) == (0.0, 0.0)
               for m in cycle.first_frames)
    assert board.emulator.setpoints == (0.0, 0.0)
    assert controller.arbiter.active_source(0.0) is None


def test_board_reset_while_unplugged_is_stopped_then_released_saying_so_gets_the_profile(
    any_board: EmulatorHandle,
) -> None:
    """Lost sight of in Run and found in Config: a reset, or the user button's long press
    (driving, no watchdog), which look the same. Emergency_Begin before anything else, the
    profile only after the operator says the board was reset."""
    board = any_board
    profile = load_requests(DEMO_PROFILE_PATH)
    with running_client(server_settings(board)) as client:
        to_run(client)
        cycle = unplug_replug(client, board, reset=True, hold=0.3)
        caught = client.get("/api/state").json()
        unsaid = client.post("/api/emergency", json={"active": False})
        with board.lock:
            mark = len(board.emulator.received)
        said = client.post("/api/emergency", json={"active": False, "board_reset": True})
        controller = controller_of(client)
        wait_for(lambda: not controller.model.profile_pending, what="the profile")
        state = client.get("/api/state").json()
        with board.lock:
            later = [f.message for f in list(board.emulator.received)[mark:] if f.message]
    kinds = [m.type for m in cycle.first_frames]
    assert kinds[:3] == [MessageType.Run_SetVelocity, MessageType.Config_LED,  # zero, probe
                         MessageType.Emergency_Begin]
    assert MessageType.Config_Robot not in kinds[:3]  # nothing configured while it may drive
    assert caught["needs_reset"] == Hazard.FOUND_IN_CONFIG.message
    assert caught["emergency"]["latched"]
    assert unsaid.status_code == 409 and unsaid.json()["sent"] is False
    assert said.status_code == 200, said.text
    kinds_later = [m.type for m in later]
    released = kinds_later.index(MessageType.Emergency_End)
    # before the release only the Emergency polls went out: status and the Config probe
    assert set(kinds_later[:released]) <= {MessageType.Run_GetStatus, MessageType.Config_LED}
    pushed = [m for m in later if m.type in {r.type for r in profile}][-len(profile):]
    assert [encode(m) for m in pushed] == [encode(r) for r in profile]  # float32 on the wire
    assert state["mode"] == "config" == truth_mode(board)
    robot = next(r for r in profile if r.type is MessageType.Config_Robot)
    assert state["config"]["robot"]["baseline"] == robot.baseline  # type: ignore[attr-defined]
