"""A QR code of the dashboard URL, as text for the terminal and the log (segno)."""

from __future__ import annotations

import io

import segno


def qr_text(url: str) -> str:
    """url as a QR code in Unicode half blocks (two modules per line), no colour codes."""
    code = segno.make(url, error="l", micro=False)
    out = io.StringIO()
    code.terminal(out=out, compact=True, border=2)
    return out.getvalue().rstrip("\n")
