"""WebSocket limits every server of ours applies (the API's and Foxglove's)."""

WS_MAX_MESSAGE = 64 * 1024
"""bytes: the largest WebSocket message accepted (teleop messages are ~40 bytes)."""
WS_PING_INTERVAL = 5.0
WS_PING_TIMEOUT = 5.0
"""s: a WebSocket peer that answers no ping within this is dropped (uvicorn's default: 20 s)."""
