"""Live fan-out of one session to any number of viewers, with per-viewer back-pressure.

The runner publishes every message once, from its own thread, without waiting: the text is
appended to each viewer's queue under a lock and the event loop is woken once. Each viewer
has a sender task (:meth:`Broadcaster.serve`) that drains its own queues onto its WebSocket,
so a viewer whose browser reads slowly only blocks its own task:

* telemetry goes into a bounded queue (``capacity`` messages, 2 s at 20 Hz by default);
  when it is full the *oldest* message is dropped and counted, and before the next message
  it does get, the viewer is told how many it missed (``{"type": "dropped", ...}``);
* events (state changes, faults, repetitions) are never dropped: they sit in their own queue
  and are sent first. A viewer that lets ``event_capacity`` events pile up is hopelessly
  behind and is disconnected (``overflowed``), never slowing the others.

Neither the runner nor other viewers ever wait for a viewer.
"""

from __future__ import annotations

import asyncio
import itertools
import json
import threading
from collections import deque
from collections.abc import Awaitable, Callable
from dataclasses import dataclass

DEFAULT_CAPACITY = 40  # telemetry messages per viewer: 2 s at the 20 Hz host rate
DEFAULT_EVENT_CAPACITY = 256

_ids = itertools.count(1)


@dataclass(frozen=True)
class ViewerStats:
    """Counters of one viewer since it connected."""

    viewer_id: int
    user_id: int | None
    sent: int
    dropped: int
    queued: int


class Viewer:
    """One connected viewer's queues and counters (touched under the broadcaster's lock)."""

    def __init__(self, capacity: int, event_capacity: int, user_id: int | None) -> None:
        self.id = next(_ids)
        self.user_id = user_id
        self.telemetry: deque[str] = deque(maxlen=capacity)
        self.events: deque[str] = deque()
        self.event_capacity = event_capacity
        self.dropped = 0
        self.unreported_drops = 0
        self.sent = 0
        self.overflowed = False
        self.answers_owed = 0  # requests of this viewer not yet answered (see expect_answer)
        self.wake = asyncio.Event()

    def take(self) -> list[str]:
        """Everything queued, events first, then a drop notice, then telemetry."""
        out = list(self.events)
        self.events.clear()
        if self.unreported_drops:
            out.append(
                json.dumps(
                    {"type": "dropped", "count": self.unreported_drops, "total": self.dropped}
                )
            )
            self.unreported_drops = 0
        out.extend(self.telemetry)
        self.telemetry.clear()
        return out


class Broadcaster:
    """The viewers of one session (create it on the event loop that serves them)."""

    def __init__(
        self,
        loop: asyncio.AbstractEventLoop,
        capacity: int = DEFAULT_CAPACITY,
        event_capacity: int = DEFAULT_EVENT_CAPACITY,
    ) -> None:
        self.loop = loop
        self.capacity = capacity
        self.event_capacity = event_capacity
        self._lock = threading.Lock()
        self._viewers: list[Viewer] = []
        self._wake_pending = False
        self.closed = False
        self.published = 0

    # --- publishing (any thread, never waits) -------------------------------------------------

    def publish_telemetry(self, text: str) -> None:
        """Queue one telemetry message for every viewer, dropping each one's oldest if full."""
        with self._lock:
            self.published += 1
            for v in self._viewers:
                if len(v.telemetry) == v.telemetry.maxlen:
                    v.dropped += 1
                    v.unreported_drops += 1
                v.telemetry.append(text)
            self._schedule_wake()

    def publish_event(self, text: str) -> None:
        """Queue one event for every viewer (never dropped; see the module doc)."""
        with self._lock:
            for v in self._viewers:
                if len(v.events) >= v.event_capacity:
                    v.overflowed = True
                else:
                    v.events.append(text)
            self._schedule_wake()

    def expect_answer(self, viewer: Viewer) -> None:
        """``viewer`` sent a request whose answer :meth:`answer` will queue: its stream does
        not end before that answer is sent, even if the session ends meanwhile (an emergency
        stop ends the session before its own result is known)."""
        with self._lock:
            viewer.answers_owed += 1

    def answer(self, viewer: Viewer, text: str) -> None:
        """Queue a message for one viewer only: the answer to a request announced with
        :meth:`expect_answer`."""
        with self._lock:
            viewer.answers_owed = max(0, viewer.answers_owed - 1)
            viewer.events.append(text)
            self._schedule_wake()

    def close(self) -> None:
        """The session has ended: viewers get what is queued, then their streams end."""
        with self._lock:
            self.closed = True
            self._schedule_wake()

    def _schedule_wake(self) -> None:
        if self._wake_pending or self.loop.is_closed():
            return
        self._wake_pending = True
        try:
            self.loop.call_soon_threadsafe(self._wake_all)
        except RuntimeError:  # the loop has stopped (service shutting down)
            self._wake_pending = False

    def _wake_all(self) -> None:
        with self._lock:
            self._wake_pending = False
            viewers = list(self._viewers)
        for v in viewers:
            v.wake.set()

    # --- viewers (event loop) -----------------------------------------------------------------

    def add_viewer(self, user_id: int | None = None) -> Viewer:
        viewer = Viewer(self.capacity, self.event_capacity, user_id)
        with self._lock:
            self._viewers.append(viewer)
            if self.closed:
                viewer.wake.set()
        return viewer

    def remove_viewer(self, viewer: Viewer) -> None:
        with self._lock:
            if viewer in self._viewers:
                self._viewers.remove(viewer)

    def stats(self) -> list[ViewerStats]:
        with self._lock:
            return [
                ViewerStats(v.id, v.user_id, v.sent, v.dropped, len(v.telemetry) + len(v.events))
                for v in self._viewers
            ]

    async def serve(self, viewer: Viewer, send: Callable[[str], Awaitable[None]]) -> str:
        """Send ``viewer``'s messages with ``send`` until the session ends, the viewer falls
        hopelessly behind, or ``send`` fails (the caller handles the disconnect); returns why
        it stopped: ``"ended"`` or ``"overflowed"``."""
        try:
            while True:
                await viewer.wake.wait()
                viewer.wake.clear()
                with self._lock:
                    batch = viewer.take()
                    overflowed, closed = viewer.overflowed, self.closed
                for text in batch:
                    await send(text)
                    viewer.sent += 1
                if overflowed:
                    return "overflowed"
                if closed:
                    with self._lock:
                        idle = not viewer.events and not viewer.telemetry
                        if idle and not viewer.answers_owed:
                            return "ended"
        finally:
            self.remove_viewer(viewer)
