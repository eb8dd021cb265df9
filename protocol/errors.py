"""Errors raised by the protocol package (all of them are the remote side's fault: bad bytes)."""


class ProtocolError(Exception):
    """Base of every error a frame can cause."""


class FrameLengthError(ProtocolError):
    """A frame is not exactly 41 bytes long."""


class CrcError(ProtocolError):
    """A frame's CRC field does not match the CRC of its contents."""

    def __init__(self, received: int, computed: int) -> None:
        super().__init__(f"CRC mismatch: frame 0x{received:08X}, contents 0x{computed:08X}")
        self.received = received
        self.computed = computed


class UnknownTypeError(ProtocolError):
    """A frame's type byte names no message type (11 or more)."""

    def __init__(self, type_id: int) -> None:
        super().__init__(f"unknown message type {type_id}")
        self.type_id = type_id
