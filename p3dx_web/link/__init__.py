"""Bytes and frames: the serial port, one request one answer, the one thread owning the link."""
