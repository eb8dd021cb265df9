"""What the API says, in words a new operator understands: LED limits, config in Run, a body
without a Content-Type, who cancelled a motion, the offline docs, and the teleop history."""

from __future__ import annotations

import json
import time
from typing import Any

import httpx
from fastapi.testclient import TestClient
from websockets.sync.client import connect

from emulator.transport import EmulatorHandle
from protocol import MessageType

from .conftest import live_server, sent, server_settings, wait_for

LED = {"voltage_red": 11.0, "voltage_orange": 12.0, "voltage_hysteresis": 0.1,
       "update_period": 200}


def errors_of(response: httpx.Response) -> list[dict[str, Any]]:
    assert response.status_code == 422, response.text
    detail: list[dict[str, Any]] = response.json()["detail"]
    return detail


def test_led_messages_name_the_rule_in_volts(client: TestClient, board: EmulatorHandle) -> None:
    before = len(sent(board, MessageType.Config_LED))
    zero = errors_of(client.put("/api/config/led", json={**LED, "voltage_red": 0.0}))
    assert [(e["loc"], e["msg"].split(" (")[0]) for e in zero] == [
        (["body", "voltage_red"], "must be above 0 V")]
    assert "1.4" not in json.dumps(zero) and "0000000" not in json.dumps(zero)
    hysteresis = errors_of(client.put("/api/config/led",
                                      json={**LED, "voltage_hysteresis": -0.1}))
    assert [(e["loc"], e["msg"]) for e in hysteresis] == [
        (["body", "voltage_hysteresis"], "must be 0 V or more")]
    for red, orange in ((13.0, 12.0), (12.0, 12.0)):
        order = errors_of(client.put("/api/config/led", json={
            **LED, "voltage_red": red, "voltage_orange": orange}))
        assert len(order) == 1 and "voltage_red" in order[0]["msg"], order
        assert "voltage_orange" in order[0]["msg"] and f"{red:g} V" in order[0]["msg"]
    assert len(sent(board, MessageType.Config_LED)) == before  # nothing reached the board
    assert client.put("/api/config/led", json=LED).status_code == 200


def test_config_in_run_explains_like_the_mode_change(client: TestClient) -> None:
    assert client.post("/api/mode", json={"mode": "run"}).status_code == 200
    mode = client.post("/api/mode", json={"mode": "config"})
    assert mode.status_code == 409
    for kind, body in (("led", LED),):
        answer = client.put(f"/api/config/{kind}", json=body)
        assert answer.status_code == 409
        out = answer.json()
        assert out["result"] == "Error_Command_NotAvailable"
        assert "Config mode only" in out["detail"] and "Run" in out["detail"]
        # the mode change's own explanation, minus its "not sent" (this one went out)
        assert mode.json()["detail"].removeprefix("not sent: ") in out["detail"]


def test_a_body_without_content_type_says_json_is_expected(client: TestClient) -> None:
    plain = client.post("/api/mode", content=b'{"mode": "run"}')
    [error] = errors_of(plain)
    assert error["msg"].startswith("a JSON body is expected (Content-Type: application/json)")
    assert "dictionary" not in error["msg"]
    [array] = errors_of(client.post("/api/mode", json=["run"]))
    assert array["msg"] == "the body must be a JSON object ({...})"
    [missing] = errors_of(client.post("/api/mode"))
    assert "none was sent" in missing["msg"]
    assert client.get("/api/state").json()["mode"] == "config"  # nothing changed


def test_cancel_says_who(client: TestClient) -> None:
    assert client.post("/api/mode", json={"mode": "run"}).status_code == 200
    for query, reason in (("?by=page", "cancelled from a dashboard"),
                          ("", "cancelled by a REST client")):
        assert client.post("/api/motion", json={"kind": "drive", "distance": 3.0}
                           ).status_code == 202
        answer = client.delete("/api/motion" + query)
        assert (answer.json()["state"], answer.json()["reason"]) == ("cancelled", reason)
    assert client.delete("/api/motion?by=someone").status_code == 422


def test_docs_are_offline_and_name_every_command_source(client: TestClient) -> None:
    redoc = client.get("/redoc").text
    script_url = redoc.split('<script src="')[1].split('"')[0]
    assert script_url.startswith("/")
    script = client.get(script_url)
    assert script.status_code == 200 and len(script.text) > 100_000
    assert "cdn.redoc.ly" not in script.text and "cdn." not in redoc
    description = client.get("/openapi.json").json()["info"]["description"]
    for source in ("teleop", "rest", "server", "ros2", "foxglove", "motion"):
        assert f"`{source}`" in description, source


def test_info_names_the_replay_or_none(client: TestClient) -> None:
    assert client.get("/api/info").json()["replay"] is None


def test_a_new_teleop_client_gets_the_history_in_order(board: EmulatorHandle) -> None:
    with live_server(server_settings(board)) as url:
        wait_for(lambda: httpx.get(url + "/api/state").json()["mode"] == "config",
                 what="config mode")
        assert httpx.post(url + "/api/mode", json={"mode": "run"}).status_code == 200
        assert httpx.post(url + "/api/emergency", json={"active": True}).status_code == 200
        assert httpx.post(url + "/api/emergency", json={"active": False}).status_code == 200
        with connect(url.replace("http", "ws", 1) + "/ws/teleop", open_timeout=5) as socket:
            first = json.loads(socket.recv(timeout=5))
        assert first["type"] == "history" and first["boot"]
        entries = first["events"]
        seqs = [e["seq"] for e in entries]
        assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)
        stamps = [e["stamp"] for e in entries]
        assert stamps == sorted(stamps) and stamps[-1] <= time.time()
        kinds = [(e["kind"], e.get("mode") or e.get("latched") or e.get("connected"))
                 for e in entries]
        link_up = kinds.index(("link", True))
        to_run = kinds.index(("mode", "run"))
        latched, released = kinds.index(("estop", True)), kinds.index(("estop", None))
        assert link_up < to_run < latched < released, kinds
        assert entries[latched]["source"] == "api"


def test_foxglove_and_ros2_validate_with_the_same_schema() -> None:
    """The LED rules live in the schema; the other control surfaces use that very class."""
    from p3dx_web.core.schemas import LedConfig
    from p3dx_web.foxglove.services import MODELS
    from p3dx_web.ros2.bridge import SCHEMAS

    assert MODELS["led"] is LedConfig and SCHEMAS["led"] is LedConfig
