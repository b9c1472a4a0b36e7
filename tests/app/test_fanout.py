"""Per-viewer back-pressure of the live fan-out: a stuck viewer loses only its own frames."""

from __future__ import annotations

import asyncio
import json
import threading
import time

from app.sessions.fanout import Broadcaster


class Sink:
    """A viewer's socket: records what was sent; ``stuck`` sends never complete."""

    def __init__(self, stuck: bool = False) -> None:
        self.sent: list[str] = []
        self.release = asyncio.Event()
        if not stuck:
            self.release.set()

    async def send(self, text: str) -> None:
        await self.release.wait()
        self.sent.append(text)


def telemetry(i: int) -> str:
    return json.dumps({"type": "telemetry", "n": i})


async def settle() -> None:
    for _ in range(20):
        await asyncio.sleep(0)


def test_a_stuck_viewer_drops_its_oldest_frames_and_the_others_get_everything():
    async def main() -> None:
        b = Broadcaster(asyncio.get_running_loop(), capacity=5)
        fast, slow = Sink(), Sink(stuck=True)
        vf, vs = b.add_viewer(1), b.add_viewer(2)
        tasks = [asyncio.create_task(b.serve(vf, fast.send)),
                 asyncio.create_task(b.serve(vs, slow.send))]  # fmt: skip

        def publisher() -> None:  # the runner's thread, at the pace the fast viewer reads
            for i in range(100):
                b.publish_telemetry(telemetry(i))
                while len(fast.sent) <= i:
                    time.sleep(0.0002)
            b.publish_event(json.dumps({"type": "event", "kind": "state"}))

        t = threading.Thread(target=publisher)
        t.start()
        while t.is_alive():
            await asyncio.sleep(0.001)
        await settle()
        got = [json.loads(m) for m in fast.sent]
        assert [m["n"] for m in got if m["type"] == "telemetry"] == list(range(100))
        assert sum(m["type"] == "event" for m in got) == 1
        stats = {s.viewer_id: s for s in b.stats()}
        assert stats[vf.id].dropped == 0 and stats[vf.id].sent == 101
        # the stuck viewer holds one message in its blocked send and its 5 newest frames
        assert stats[vs.id].dropped == 100 - 1 - 5 and stats[vs.id].queued == 5 + 1
        slow.release.set()
        await settle()
        kinds = [json.loads(m)["type"] for m in slow.sent]
        assert kinds == ["telemetry", "event", "dropped"] + ["telemetry"] * 5
        notice = json.loads(slow.sent[2])
        assert notice == {"type": "dropped", "count": 94, "total": 94}
        assert [json.loads(m)["n"] for m in slow.sent[3:]] == [95, 96, 97, 98, 99]
        b.close()
        assert await asyncio.gather(*tasks) == ["ended", "ended"]
        assert b.stats() == []

    asyncio.run(main())


def test_events_are_never_dropped_but_a_viewer_buried_in_them_is_disconnected():
    async def main() -> None:
        b = Broadcaster(asyncio.get_running_loop(), capacity=2, event_capacity=3)
        fast, slow = Sink(), Sink(stuck=True)
        vf, vs = b.add_viewer(), b.add_viewer()
        tf = asyncio.create_task(b.serve(vf, fast.send))
        ts = asyncio.create_task(b.serve(vs, slow.send))
        for i in range(4):
            b.publish_event(json.dumps({"type": "event", "i": i}))
            await settle()
        assert [json.loads(m)["i"] for m in fast.sent] == [0, 1, 2, 3]
        b.publish_event(json.dumps({"type": "event", "i": 4}))  # the stuck viewer overflows
        slow.release.set()
        assert await ts == "overflowed"
        assert [json.loads(m)["i"] for m in slow.sent] == [0, 1, 2, 3]
        b.close()
        assert await tf == "ended"
        assert len(fast.sent) == 5

    asyncio.run(main())


def test_a_viewer_joining_after_the_end_is_released_at_once():
    async def main() -> None:
        b = Broadcaster(asyncio.get_running_loop())
        b.close()
        v = b.add_viewer()
        assert await asyncio.wait_for(b.serve(v, Sink().send), 1.0) == "ended"

    asyncio.run(main())


def test_an_answer_goes_to_one_viewer_only():
    async def main() -> None:
        b = Broadcaster(asyncio.get_running_loop())
        a, c = Sink(), Sink()
        va, vc = b.add_viewer(), b.add_viewer()
        tasks = [asyncio.create_task(b.serve(va, a.send)),
                 asyncio.create_task(b.serve(vc, c.send))]  # fmt: skip
        b.expect_answer(va)
        b.answer(va, '{"type": "estop_result"}')
        await settle()
        assert a.sent == ['{"type": "estop_result"}'] and c.sent == []
        b.close()
        await asyncio.gather(*tasks)

    asyncio.run(main())


def test_a_stream_ends_only_after_the_answer_it_is_owed_even_if_the_session_ended_first():
    """An emergency stop ends the session (the broadcaster closes) before the stop's own
    result is known: the viewer that asked still gets the result, then its stream ends."""

    async def main() -> None:
        b = Broadcaster(asyncio.get_running_loop())
        sink = Sink()
        v = b.add_viewer()
        b.expect_answer(v)
        served = asyncio.create_task(b.serve(v, sink.send))
        b.publish_event('{"type": "event", "state": "aborted"}')
        b.close()
        await settle()
        assert not served.done() and sink.sent == ['{"type": "event", "state": "aborted"}']
        b.answer(v, '{"type": "estop_result"}')
        assert await asyncio.wait_for(served, 1.0) == "ended"
        assert sink.sent[-1] == '{"type": "estop_result"}'

    asyncio.run(main())
