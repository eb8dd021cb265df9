"""`OdometryFanout` on a real event loop: one encode shared, bounded feeds, stuck sends dropped."""

from __future__ import annotations

import asyncio
import json

from p3dx_web.api.ws import ODOMETRY_QUEUE_SIZE, SLOW_CLIENT_TIMEOUT, OdometryFanout
from p3dx_web.core import events


def odometry(seq: int) -> events.Odometry:
    """An odometry event carrying seq."""
    return events.Odometry(stamp=float(seq), message={"seq": seq, "pose": {"x": 0.0}})


def test_every_client_gets_the_same_encoded_text_and_a_full_feed_drops_the_oldest() -> None:
    async def scenario() -> None:
        fanout = OdometryFanout()
        feeds = [fanout.subscribe() for _ in range(3)]
        for seq in range(ODOMETRY_QUEUE_SIZE + 4):
            fanout.on_event(odometry(seq))
        first = feeds[0].backlog[0]
        assert all(feed.backlog[0] is first for feed in feeds)  # encoded once, shared
        for feed in feeds:
            seqs = [json.loads(await feed.get())["seq"] for _ in range(ODOMETRY_QUEUE_SIZE)]
            assert seqs == list(range(4, ODOMETRY_QUEUE_SIZE + 4))
        fanout.unsubscribe(feeds[0])
        assert fanout.clients == 2

    asyncio.run(scenario())


def test_a_waiting_sender_wakes_on_the_next_message() -> None:
    async def scenario() -> None:
        fanout = OdometryFanout()
        feed = fanout.subscribe()
        getter = asyncio.create_task(feed.get())
        await asyncio.sleep(0)
        assert not getter.done()
        fanout.on_event(odometry(7))
        assert json.loads(await asyncio.wait_for(getter, 5))["seq"] == 7

    asyncio.run(scenario())


def test_only_a_send_stuck_longer_than_the_timeout_is_cancelled() -> None:
    async def scenario() -> None:
        loop = asyncio.get_running_loop()
        fanout = OdometryFanout()
        stuck, busy = fanout.subscribe(), fanout.subscribe()
        never: asyncio.Future[None] = loop.create_future()

        async def send_that_never_ends() -> None:
            await asyncio.shield(never)

        stuck.sender = asyncio.create_task(send_that_never_ends())
        busy.sender = asyncio.create_task(send_that_never_ends())
        await asyncio.sleep(0)
        now = loop.time()
        stuck.sending_since = now - SLOW_CLIENT_TIMEOUT - 0.1
        busy.sending_since = now - SLOW_CLIENT_TIMEOUT + 1.0
        fanout.drop_stuck(now)
        await asyncio.sleep(0)
        assert stuck.sender.cancelled()
        assert not busy.sender.done()
        busy.sender.cancel()
        never.cancel()

    asyncio.run(scenario())


def test_a_thinned_feed_sends_its_held_message_unless_it_leaves_first() -> None:
    async def scenario() -> list[list[int]]:
        fanout = OdometryFanout()
        staying, leaving, stopped = (fanout.subscribe(10.0) for _ in range(3))
        for seq in (1, 2, 3):  # within one 0.1 s period: 1 goes, 3 is held, 2 is gone
            fanout.on_event(odometry(seq))
        fanout.unsubscribe(leaving)
        await asyncio.sleep(0.3)
        fanout.stop()  # after the period: what `stopped` held already went out
        return [[json.loads(text)["seq"] for text in feed.backlog]
                for feed in (staying, leaving, stopped)]

    staying, leaving, stopped = asyncio.run(scenario())
    assert staying == [1, 3] and stopped == [1, 3]
    assert leaving == [1]  # nothing it held reaches a client that left
