"""WebSocket clients in a process of their own for bench/critical_path.py: read everything.

`python -m bench.ws_drain URL[|SUBPROTOCOL] ...` connects one client per URL (a viser client
also sends a camera report first), prints "ready", reads on threads until stdin closes, then
prints how many messages it got. Out of the server's process, so they never take its
interpreter lock.
"""

from __future__ import annotations

import sys
import threading

from websockets.sync.client import connect


def _camera_message() -> bytes:
    """A viser client's first camera report (msgpack), as a browser sends it."""
    import msgspec

    return msgspec.msgpack.encode({
        "type": "ViewerCameraMessage", "wxyz": (1.0, 0.0, 0.0, 0.0),
        "position": (-1.1, -1.1, 1.0), "fov": 1.0, "near": 0.01, "far": 100.0,
        "image_height": 800, "image_width": 900, "look_at": (0.0, 0.0, 0.0),
        "up_direction": (0.0, 0.0, 1.0)})


def main() -> None:
    """Connect, say ready, read until stdin closes, print the count."""
    stop = threading.Event()
    counts: list[int] = []
    threads = []
    for spec in sys.argv[1:]:
        url, _, protocol = spec.partition("|")
        socket = connect(url, subprotocols=[protocol] if protocol else None,  # type: ignore[list-item]
                         open_timeout=20, max_queue=None)
        if protocol.startswith("viser"):
            socket.send(_camera_message())
        slot = len(counts)
        counts.append(0)

        def read(socket: object = socket, slot: int = slot) -> None:
            try:
                while not stop.is_set():
                    try:
                        socket.recv(timeout=0.2)  # type: ignore[attr-defined]
                        counts[slot] += 1
                    except TimeoutError:
                        continue
            except Exception:  # the server closed it: nothing more to read
                return

        thread = threading.Thread(target=read, daemon=True)
        thread.start()
        threads.append(thread)
    print("ready", flush=True)
    sys.stdin.read()
    stop.set()
    for thread in threads:
        thread.join(timeout=2)
    print(sum(counts), flush=True)


if __name__ == "__main__":
    main()
