"""Foxglove tests reuse the server fixtures of tests/web (a real emulator on a real pty)."""

from tests.web.conftest import board, no_leaked_threads

__all__ = ["board", "no_leaked_threads"]
