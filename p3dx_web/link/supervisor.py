"""`Supervisor`: what the link asks the layer above before and after each exchange.

The link moves bytes; it does not decide what the board's answers mean. Whatever owns that
knowledge (the safety model, `safety/model.py`) is injected into `RobotLink` as a
`Supervisor`: it is told every exchange and every link event on the link thread, sends the
follow-ups an answer calls for through `transact`, and says what may go out next.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

from p3dx_web.core.types import RobotMode
from p3dx_web.link.wire import LinkError
from protocol import EmergencyBegin, Request, Response

Transact = Callable[[Request], Response | None]
"""One request → one answer through the port (None: no answer)."""


class RequestVetoed(LinkError):
    """The layer above refused a queued request at the moment it would have gone out."""


class Supervisor(Protocol):
    """The link's safety policy, from the layer above (all calls on the link thread)."""

    @property
    def mode(self) -> RobotMode:
        """The board's mode as inferred so far."""
        ...

    def after(self, request: Request, answer: Response | None, transact: Transact) -> None:
        """Learn from one exchange, then send whatever it calls for through transact."""

    def relearn(self, *, after_action: bool) -> list[Request]:
        """The link came up (or the board may have changed under it): forget the mode; the
        requests to send first, in order (each is then passed to `after`)."""
        ...

    def learned(self) -> None:
        """The re-learning requests have gone out."""

    def link_lost(self) -> None:
        """The port went down or the board stopped answering."""

    def unsolicited(self) -> None:
        """The board sent a frame nobody asked for (fault pin, UART error)."""

    def vetoes(self, request: Request) -> str | None:
        """Why request must not go out now, decided when it would (None: it may). A
        request queued from another thread is judged here, against what the link knows."""
        ...

    def velocity_allowed(self) -> bool:
        """Whether a velocity from the slot may go out now."""
        ...

    def poll_request(self) -> Request | None:
        """What to poll with outside Run; None for the Run poll (velocity or status)."""
        ...


def send_retrying(request: Request, transact: Transact) -> Response | None:
    """One transaction; an Emergency_Begin that drew no answer is sent twice more."""
    answer = transact(request)
    for _ in range(2 if isinstance(request, EmergencyBegin) and answer is None else 0):
        answer = answer or transact(request)
    return answer
