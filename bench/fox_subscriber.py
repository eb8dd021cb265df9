"""A Foxglove client in its own process for bench/foxglove.py: subscribe to every channel, read.

`python -m bench.fox_subscriber ws://127.0.0.1:PORT SECONDS` prints how many data messages it
got. Written from the protocol spec (JSON ops, binary opcode 0x01), not the server's code.
"""

from __future__ import annotations

import json
import sys
import time

from websockets.sync.client import connect


def main() -> None:
    """Subscribe to all advertised channels and count data messages for the given seconds."""
    url, seconds = sys.argv[1], float(sys.argv[2])
    count = 0
    with connect(url, subprotocols=["foxglove.websocket.v1"],  # type: ignore[list-item]
                 open_timeout=10, max_queue=None) as ws:
        end = time.monotonic() + seconds
        subscribed = False
        while time.monotonic() < end:
            try:
                message = ws.recv(timeout=0.2)
            except TimeoutError:
                continue
            if isinstance(message, str):
                data = json.loads(message)
                if data["op"] == "advertise" and not subscribed:
                    ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                        {"id": c["id"], "channelId": c["id"]} for c in data["channels"]]}))
                    subscribed = True
                    print("subscribed", flush=True)
            elif message[:1] == b"\x01":
                count += 1
    print(count, flush=True)


if __name__ == "__main__":
    main()
