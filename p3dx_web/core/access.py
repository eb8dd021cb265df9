"""Who may change the robot: token and Origin checks for HTTP and WebSocket, as ASGI middleware.

Rules (README, "Safety and access"):
- A request that changes anything (POST, PUT, PATCH, DELETE; the `/ws/teleop` upgrade) from a
  browser must come from the server's own origin, or one listed with `--allow-origin`. A
  request without an `Origin` header is a program (curl, httpx), not a browser page, and is
  let through to the token check.
- Without a token the server only trusts loopback `Host` names, so a DNS-rebinding page
  (evil.example resolving to 127.0.0.1) gets 403 too.
- With a token, every changing request needs it: `Authorization: Bearer <token>` or `?token=`.
  Reads stay open unless `private` is set; `/api/health` and the static page always stay open.
- Request bodies over `max_body` bytes get 413 (declared or streamed).
"""

from __future__ import annotations

import hmac
import ipaddress
import json
import secrets
from collections.abc import Awaitable, Callable, Iterable, MutableMapping
from dataclasses import dataclass, field
from typing import Any
from urllib.parse import parse_qs, urlsplit

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]

UNSAFE_METHODS = frozenset({"POST", "PUT", "PATCH", "DELETE"})
CONTROL_WEBSOCKETS = frozenset({"/ws/teleop"})
ALWAYS_OPEN = frozenset({"/api/health"})
LOOPBACK_NAMES = frozenset({"localhost", "localhost.localdomain"})
MAX_BODY_BYTES = 64 * 1024


def generate_token() -> str:
    """A fresh random token for a server that serves a network."""
    return secrets.token_urlsafe(24)


def is_loopback_host(host: str) -> bool:
    """True for 127.0.0.0/8, ::1 and localhost (host without port, brackets allowed)."""
    host = host.strip("[]").lower()
    if host in LOOPBACK_NAMES:
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def split_host(host_header: str) -> str:
    """The host part of a Host header ("127.0.0.1:8000" → "127.0.0.1", "[::1]:80" → "[::1]")."""
    if host_header.startswith("["):
        return host_header.split("]", 1)[0] + "]"
    return host_header.rsplit(":", 1)[0] if host_header.count(":") == 1 else host_header


@dataclass(frozen=True)
class AccessPolicy:
    """What the server requires of a request before it may read or change anything."""

    token: str | None = None
    private: bool = False
    allowed_origins: frozenset[str] = field(default_factory=frozenset)
    max_body: int = MAX_BODY_BYTES

    @classmethod
    def build(
        cls, token: str | None, private: bool, allow_origin: Iterable[str] = ()
    ) -> AccessPolicy:
        """Normalise the settings into a policy (origins compared without a trailing slash)."""
        origins = frozenset(o.rstrip("/").lower() for o in allow_origin if o)
        return cls(token=token or None, private=private, allowed_origins=origins)

    def origin_allowed(self, origin: str | None, host_header: str | None) -> bool:
        """True if the Origin is absent, the server's own, or listed; and the Host is trusted."""
        host = (host_header or "").lower()
        if self.token is None and not is_loopback_host(split_host(host)):
            return False
        if origin is None:
            return True
        origin = origin.rstrip("/").lower()
        if origin in self.allowed_origins:
            return True
        parts = urlsplit(origin)
        return parts.scheme in ("http", "https") and parts.netloc == host

    def token_matches(self, presented: str | None) -> bool:
        """True if no token is required or presented equals it (constant-time)."""
        if self.token is None:
            return True
        return presented is not None and hmac.compare_digest(presented, self.token)

    def needs_token(self, scope_type: str, method: str, path: str) -> bool:
        """True if this request must carry the token."""
        if self.token is None or path in ALWAYS_OPEN:
            return False
        if scope_type == "websocket":
            return path in CONTROL_WEBSOCKETS or self.private
        if method in UNSAFE_METHODS:
            return True
        return self.private and (path.startswith("/api/") or path == "/openapi.json")

    def is_change(self, scope_type: str, method: str, path: str) -> bool:
        """True for requests that change the robot (the ones the Origin check guards)."""
        if scope_type == "websocket":
            return path in CONTROL_WEBSOCKETS or self.private
        return method in UNSAFE_METHODS


def _headers(scope: Scope) -> dict[str, str]:
    """Request headers, lower-cased names, latin-1 decoded (last one wins)."""
    return {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope.get("headers", [])}


def presented_token(scope: Scope, headers: dict[str, str]) -> str | None:
    """The token from `Authorization: Bearer`, else from the `token` query parameter."""
    auth = headers.get("authorization", "")
    if auth[:7].lower() == "bearer ":
        return auth[7:].strip()
    query = parse_qs(scope.get("query_string", b"").decode("latin-1"))
    values = query.get("token")
    return values[0] if values else None


class AccessMiddleware:
    """ASGI middleware enforcing an AccessPolicy on HTTP requests and WebSocket upgrades."""

    def __init__(self, app: ASGIApp, policy: AccessPolicy) -> None:
        self.app = app
        self.policy = policy

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        """Refuse what the policy refuses; pass the rest on (with a body size limit)."""
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        refusal = self.refusal(scope)
        if refusal is not None:
            status, message = refusal
            if scope["type"] == "websocket":
                await send({"type": "websocket.close", "code": 1008, "reason": message})
            else:
                await _send_json(send, status, {"detail": message})
            return
        if scope["type"] == "http":
            headers = _headers(scope)
            declared = headers.get("content-length", "0")
            if not declared.isdigit() or int(declared) > self.policy.max_body:
                await _send_json(send, 413, {"detail": "request body too large"})
                return
            if "content-length" not in headers:
                body = await _read_body(receive, self.policy.max_body)
                if body is None:
                    await _send_json(send, 413, {"detail": "request body too large"})
                    return
                receive = _replay(body, receive)
        await self.app(scope, receive, send)

    def refusal(self, scope: Scope) -> tuple[int, str] | None:
        """(status, reason) if the request is refused, else None."""
        policy, kind = self.policy, scope["type"]
        method = scope.get("method", "GET")
        path = scope.get("path", "/")
        headers = _headers(scope)
        if policy.is_change(kind, method, path) and not policy.origin_allowed(
            headers.get("origin"), headers.get("host")
        ):
            return 403, "cross-origin request refused (Origin or Host not trusted)"
        if policy.needs_token(kind, method, path) and not policy.token_matches(
            presented_token(scope, headers)
        ):
            return 401, "a valid token is required (Authorization: Bearer <token> or ?token=)"
        return None


async def _read_body(receive: Receive, limit: int) -> bytes | None:
    """Read a streamed (chunked) body whole; None if it grows past limit."""
    chunks: list[bytes] = []
    size = 0
    while True:
        message = await receive()
        if message["type"] != "http.request":
            return b"".join(chunks)
        chunk = message.get("body", b"")
        size += len(chunk)
        if size > limit:
            return None
        chunks.append(chunk)
        if not message.get("more_body", False):
            return b"".join(chunks)


def _replay(body: bytes, receive: Receive) -> Receive:
    """A receive that yields body once, then defers to the real one (for disconnects)."""
    done = False

    async def replayed() -> Message:
        nonlocal done
        if done:
            return await receive()
        done = True
        return {"type": "http.request", "body": body, "more_body": False}

    return replayed


async def _send_json(send: Send, status: int, body: dict[str, Any]) -> None:
    """Send a complete JSON response."""
    payload = json.dumps(body).encode()
    headers = [
        (b"content-type", b"application/json"),
        (b"content-length", str(len(payload)).encode()),
    ]
    if status == 401:
        headers.append((b"www-authenticate", b"Bearer"))
    await send({"type": "http.response.start", "status": status, "headers": headers})
    await send({"type": "http.response.body", "body": payload})
