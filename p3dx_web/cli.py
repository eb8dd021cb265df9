"""`p3dx-web`: start the server (stub until its issue lands)."""

from __future__ import annotations

import argparse


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface."""
    return argparse.ArgumentParser(prog="p3dx-web", description=__doc__)


def main(argv: list[str] | None = None) -> int:
    """Entry point."""
    build_parser().parse_args(argv)
    return 0
