"""The event bus: in-order delivery on the loop, per-kind routing, isolation of outputs."""

from __future__ import annotations

import asyncio
import threading
from dataclasses import dataclass, field

import pytest

from p3dx_web.core import events


@dataclass
class Recorder:
    """A listener that keeps what it is given (and can be told to fail)."""

    accepts: tuple[type[events.Event], ...] = ()
    seen: list[events.Event] = field(default_factory=list)
    threads: set[int] = field(default_factory=set)
    fail: bool = False
    stopped: int = 0

    def on_event(self, event: events.Event) -> None:
        self.threads.add(threading.get_ident())
        if self.fail:
            raise RuntimeError("an output broke")
        self.seen.append(event)

    def stop(self) -> None:
        self.stopped += 1


def odometry(seq: int) -> events.Odometry:
    return events.Odometry(float(seq), {"seq": seq, "pose": {"x": 0.0, "y": 0.0, "theta": 0.0}})


def test_events_from_another_thread_arrive_in_order_on_the_loop_thread() -> None:
    async def main() -> tuple[Recorder, int]:
        bus = events.EventBus(asyncio.get_running_loop())
        listener = Recorder()
        bus.add_listener(listener)
        publisher = threading.Thread(target=lambda: [bus.publish(odometry(i)) for i in range(500)])
        publisher.start()
        publisher.join()
        for _ in range(100):
            if len(listener.seen) == 500:
                break
            await asyncio.sleep(0.01)
        return listener, threading.get_ident()

    listener, loop_thread = asyncio.run(main())
    assert [e.message["seq"] for e in listener.seen] == list(range(500))  # type: ignore[attr-defined]
    assert listener.threads == {loop_thread}


def test_a_listener_gets_only_the_kinds_it_accepts_and_wants_says_who_listens() -> None:
    async def main() -> None:
        bus = events.EventBus(asyncio.get_running_loop())
        assert not bus.wants(events.WireFrame)
        odo = Recorder(accepts=(events.Odometry,))
        everything = Recorder()
        bus.add_listener(odo)
        assert not bus.wants(events.WireFrame) and bus.wants(events.Odometry)
        bus.add_listener(everything)
        assert bus.wants(events.WireFrame)
        bus.publish(odometry(1))
        bus.publish(events.WireFrame(1.0, "tx", b"\x00", True))
        assert [type(e) for e in odo.seen] == [events.Odometry]
        assert [type(e) for e in everything.seen] == [events.Odometry, events.WireFrame]

    asyncio.run(main())


def test_a_failing_output_neither_stops_the_others_nor_the_publisher() -> None:
    async def main() -> None:
        bus = events.EventBus(asyncio.get_running_loop())
        broken, healthy = Recorder(fail=True), Recorder()
        bus.add_listener(broken)
        bus.add_listener(healthy)
        bus.publish(odometry(1))
        bus.publish(odometry(2))
        assert len(healthy.seen) == 2

    asyncio.run(main())


def test_remove_and_stop_stop_each_listener_once_and_nothing_more_arrives() -> None:
    async def main() -> None:
        bus = events.EventBus(asyncio.get_running_loop())
        first, second = Recorder(), Recorder()
        bus.add_listener(first)
        bus.add_listener(second)
        bus.remove_listener(first)
        bus.remove_listener(first)
        bus.publish(odometry(1))
        bus.stop()
        bus.publish(odometry(2))
        assert (first.stopped, second.stopped) == (1, 1)
        assert first.seen == [] and len(second.seen) == 1
        assert bus.listeners == ()

    asyncio.run(main())


def test_odometry_is_encoded_once_however_many_ask() -> None:
    event = odometry(7)
    assert event.encoded is event.encoded
    assert '"seq": 7' in event.encoded


def test_publishing_after_the_loop_closed_is_dropped_quietly() -> None:
    loop = asyncio.new_event_loop()
    bus = events.EventBus(loop)
    bus.add_listener(Recorder())
    loop.close()
    bus.publish(odometry(1))  # must not raise: the server is stopping


@pytest.mark.parametrize("kind", [events.Odometry, events.StateChanged, events.WireFrame])
def test_every_event_is_frozen(kind: type[events.Event]) -> None:
    assert kind.__dataclass_params__.frozen  # type: ignore[attr-defined]
