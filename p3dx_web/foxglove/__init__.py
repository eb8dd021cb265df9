"""Foxglove live: the recording's channels over the Foxglove WebSocket protocol, behind the
server's own access layer (foxglove-sdk's server has no Origin check and no authentication)."""
