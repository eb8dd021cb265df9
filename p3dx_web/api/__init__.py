"""The HTTP API and WebSockets: routers, schemas in use, access control, offline docs."""
