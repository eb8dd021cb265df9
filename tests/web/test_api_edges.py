"""The API's edges as a newcomer meets them: idempotent mode, 405 with Allow, one limit
message, float32 bounds in words, odometry age, the e-stop's source, offline docs."""

from __future__ import annotations

import re
import time

import pytest
from fastapi.testclient import TestClient

from emulator.transport import EmulatorHandle
from protocol import MessageType

from .conftest import sent, wait_for

GAINS = {"proportional": 1.0, "integral": 2.0, "derivative": 3.0}


def test_asking_for_the_mode_in_force_succeeds_and_sends_nothing(
    client: TestClient, board: EmulatorHandle
) -> None:
    before = len(sent(board, MessageType.ModeChange_Config))
    response = client.post("/api/mode", json={"mode": "config"})
    assert response.status_code == 200, response.text
    assert response.json() == {"result": "Ok", "code": 0,
                               "note": "already in config mode; nothing sent"}
    assert len(sent(board, MessageType.ModeChange_Config)) == before


@pytest.mark.parametrize(("method", "path", "allow"), [
    ("GET", "/api/mode", "POST"), ("GET", "/api/emergency", "POST"),
    ("GET", "/api/velocity", "POST"), ("DELETE", "/api/config/pid", "GET, PUT"),
    ("POST", "/api/state", "GET"),
])
def test_a_known_path_with_another_method_is_405_with_allow(
    client: TestClient, method: str, path: str, allow: str
) -> None:
    response = client.request(method, path)
    assert response.status_code == 405, response.text
    assert response.headers["allow"] == allow
    assert client.get("/api/no-such-thing").status_code == 404


@pytest.mark.parametrize(("body", "says"), [
    ({"linear": 0.76, "angular": 0.0}, "|linear| must be at most 0.75 m/s"),
    ({"linear": 1e308, "angular": 0.0}, "|linear| must be at most 0.75 m/s"),
    ({"linear": 0.0, "angular": 2.1}, "|angular| must be at most 2.0 rad/s"),
    ({"linear": 0.0, "angular": -1e308}, "|angular| must be at most 2.0 rad/s"),
])
def test_a_velocity_over_the_limit_names_the_limit_in_force(
    client: TestClient, board: EmulatorHandle, body: dict[str, float], says: str
) -> None:
    before = len(sent(board, MessageType.Run_SetVelocity))
    response = client.post("/api/velocity", json=body)
    assert response.status_code == 422
    messages = [error["msg"] for error in response.json()["detail"]]
    assert len(messages) == 1 and messages[0].startswith(says), messages
    assert len(sent(board, MessageType.Run_SetVelocity)) == before


def test_a_huge_pid_gain_is_refused_as_not_a_float32(client: TestClient) -> None:
    body = {"left": {**GAINS, "proportional": 1e39}, "right": GAINS, "cross": GAINS}
    response = client.put("/api/config/pid", json=body)
    assert response.status_code == 422
    (error,) = response.json()["detail"]
    assert "float32" in error["msg"]
    assert not re.search(r"\d{10,}", error["msg"]), error["msg"]


def test_state_and_odometry_carry_the_age_of_the_last_status(client: TestClient) -> None:
    assert client.get("/api/state").json()["odometry_age"] is None
    assert client.post("/api/mode", json={"mode": "run"}).status_code == 200
    wait_for(lambda: client.get("/api/state").json()["odometry"]["stale"] is False, 10,
             "fresh odometry")
    assert client.get("/api/state").json()["odometry_age"] < 5.0  # polled at 50 Hz
    assert client.post("/api/emergency", json={"active": True}).status_code == 200
    time.sleep(1.0)  # the board answers no status in Emergency
    state = client.get("/api/state").json()
    assert state["odometry_age"] >= 0.9
    assert client.get("/api/odometry").json()["age"] >= 0.9
    assert client.post("/api/emergency", json={"active": False}).status_code == 200


def test_the_estop_names_the_dashboard_that_latched_it(client: TestClient) -> None:
    response = client.post("/api/emergency", json={"active": True, "client": "ab12cd34"})
    assert response.json()["emergency"]["source"] == "page:ab12cd34"
    assert client.post("/api/emergency", json={"active": False}).status_code == 200
    response = client.post("/api/emergency", json={"active": True, "client": "<b>"})
    assert response.status_code == 422  # nothing odd reaches the banner
    assert client.get("/api/state").json()["emergency"]["latched"] is False


def test_docs_and_redoc_load_nothing_from_outside(client: TestClient) -> None:
    for page in ("/docs", "/redoc"):
        answer = client.get(page)
        # ReDoc's footer would load its logo from a CDN: the policy keeps the browser local.
        assert "img-src 'self' data:" in answer.headers["content-security-policy"]
        html = answer.text
        assert not re.search(r"https?://", html), (page, html)
        assets = re.findall(r"""(?:src|href)=["']([^"']+)["']""", html)
        assets += re.findall(r"""url: ?['"]([^'"]+)['"]""", html)
        assert any(a.endswith(".js") for a in assets), assets
        for asset in assets:
            response = client.get(asset)
            assert response.status_code == 200, (page, asset)
    spec = client.get("/openapi.json").json()
    description = spec["info"]["description"]
    assert "/ws/teleop" in description and "/ws/odometry" in description
    assert '"type": "take_over"' in description
