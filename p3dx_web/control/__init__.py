"""Who may drive: the command arbiter, the controller (link ↔ asyncio), shared actions."""
