"""The access policy's decisions, as a table (the server-level tests are in test_access.py)."""

import pytest

from p3dx_web.core.access import AccessPolicy, is_loopback_host, presented_token, split_host

OPEN = AccessPolicy.build(token=None, private=False)
TOKEN = AccessPolicy.build(token="s3cret", private=False, allow_origin=["http://ops.example:9000/"])
PRIVATE = AccessPolicy.build(token="s3cret", private=True)


@pytest.mark.parametrize(
    ("host", "loopback"),
    [("127.0.0.1", True), ("127.8.9.1", True), ("[::1]", True), ("localhost", True),
     ("192.168.1.5", False), ("evil.example", False), ("0.0.0.0", False)],
)
def test_loopback_hosts(host: str, loopback: bool) -> None:
    assert is_loopback_host(host) is loopback


@pytest.mark.parametrize(
    ("header", "host"),
    [("127.0.0.1:8000", "127.0.0.1"), ("[::1]:8000", "[::1]"), ("localhost", "localhost")],
)
def test_split_host(header: str, host: str) -> None:
    assert split_host(header) == host


@pytest.mark.parametrize(
    ("policy", "origin", "host", "allowed"),
    [
        (OPEN, None, "127.0.0.1:8000", True),  # a program, not a page
        (OPEN, "http://127.0.0.1:8000", "127.0.0.1:8000", True),  # same origin
        (OPEN, "http://evil.example", "127.0.0.1:8000", False),  # cross-site hijack
        (OPEN, "http://127.0.0.1:9999", "127.0.0.1:8000", False),  # other port, other origin
        (OPEN, "http://evil.example:8000", "evil.example:8000", False),  # DNS rebinding
        (OPEN, None, "evil.example:8000", False),
        (TOKEN, "http://robot.lan:8000", "robot.lan:8000", True),  # LAN with a token
        (TOKEN, "http://ops.example:9000", "robot.lan:8000", True),  # listed origin
        (TOKEN, "http://evil.example", "robot.lan:8000", False),
        (TOKEN, "null", "robot.lan:8000", False),  # sandboxed iframe, file://
    ],
)
def test_origin_rules(policy: AccessPolicy, origin: str | None, host: str, allowed: bool) -> None:
    assert policy.origin_allowed(origin, host) is allowed


@pytest.mark.parametrize(
    ("policy", "kind", "method", "path", "needed"),
    [
        (OPEN, "http", "POST", "/api/velocity", False),
        (TOKEN, "http", "POST", "/api/velocity", True),
        (TOKEN, "http", "PUT", "/api/config/pid", True),
        (TOKEN, "http", "GET", "/api/state", False),
        (TOKEN, "websocket", "GET", "/ws/teleop", True),
        (TOKEN, "websocket", "GET", "/ws/odometry", False),
        (PRIVATE, "http", "GET", "/api/state", True),
        (PRIVATE, "websocket", "GET", "/ws/odometry", True),
        (PRIVATE, "http", "GET", "/api/health", False),
        (PRIVATE, "http", "GET", "/", False),  # the page shell holds no data
    ],
)
def test_token_needed(
    policy: AccessPolicy, kind: str, method: str, path: str, needed: bool
) -> None:
    assert policy.needs_token(kind, method, path) is needed


def test_token_comparison() -> None:
    assert TOKEN.token_matches("s3cret")
    assert not TOKEN.token_matches("s3cre")
    assert not TOKEN.token_matches(None)
    assert OPEN.token_matches(None)


def test_token_from_header_or_query() -> None:
    scope = {"query_string": b"token=from-query"}
    assert presented_token(scope, {}) == "from-query"
    assert presented_token(scope, {"authorization": "Bearer from-header"}) == "from-header"
    assert presented_token({"query_string": b""}, {}) is None
