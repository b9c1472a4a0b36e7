"""Admission control: at most ``limit`` HTTP requests inside the service at once.

Why: a request holds a database connection from its first query to its end, across several
worker-thread hops (dependencies, handler, response). With more requests in flight than
worker threads, a request holding a connection waits behind the others for its next hop
while the rest wait for its connection: past the pool's size the service served one request
per pool timeout (``docs/service-design.md``, "Admission control"). Admitting no more
requests than the pool and the thread pool can carry keeps every admitted request moving;
the others wait their turn here, on the event loop, holding nothing.

* Requests wait in arrival order (an ``asyncio.Semaphore``), at most ``max_wait_s``; more
  than ``max_queued`` waiting, or a wait that runs out, is answered at once with a 503
  problem document ``urn:exohand:problem:overloaded`` and ``Retry-After`` (an answer, not a
  hang).
* Exempt (never queued): the emergency stops (every path ending ``/estop``), the health
  probe, and WebSockets (live streams are long-lived and carry their own e-stop).
"""

from __future__ import annotations

import asyncio
import json
from collections.abc import Awaitable, Callable, MutableMapping
from typing import Any

from app.api.problems import PROBLEM_MEDIA_TYPE, PROBLEM_URN

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]

RETRY_AFTER_S = 1
EXEMPT_PATHS = frozenset({"/api/v1/health"})


def exempt(path: str) -> bool:
    """Paths that never wait for a turn: e-stops and the health probe."""
    return path in EXEMPT_PATHS or path.rstrip("/").endswith("/estop")


class Admission:
    """Pure ASGI middleware (see the module doc); counters for the benchmarks and tests."""

    def __init__(
        self, app: ASGIApp, limit: int, max_queued: int, max_wait_s: float
    ) -> None:
        self.app = app
        self.limit = limit
        self.max_queued = max_queued
        self.max_wait_s = max_wait_s
        self._turns: asyncio.Semaphore | None = None
        self.waiting = 0
        self.inside = 0
        self.refused = 0

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or exempt(scope.get("path", "")):
            await self.app(scope, receive, send)
            return
        if self._turns is None:  # created on the serving loop
            self._turns = asyncio.Semaphore(self.limit)
        if self.waiting >= self.max_queued and self._turns.locked():
            await self._refuse(scope, send, f"{self.waiting} requests are already waiting")
            return
        self.waiting += 1
        try:
            await asyncio.wait_for(self._turns.acquire(), self.max_wait_s)
        except TimeoutError:
            await self._refuse(scope, send, f"no turn within {self.max_wait_s:g} s")
            return
        finally:
            self.waiting -= 1
        self.inside += 1
        try:
            await self.app(scope, receive, send)
        finally:
            self.inside -= 1
            self._turns.release()

    async def _refuse(self, scope: Scope, send: Send, why: str) -> None:
        self.refused += 1
        body = json.dumps({
            "type": PROBLEM_URN + "overloaded", "title": "Service overloaded", "status": 503,
            "detail": f"the service is busy ({why}); retry after {RETRY_AFTER_S} s",
            "instance": scope.get("path"), "errors": [],
        }).encode()  # fmt: skip
        await send({
            "type": "http.response.start", "status": 503,
            "headers": [(b"content-type", PROBLEM_MEDIA_TYPE.encode()),
                        (b"content-length", str(len(body)).encode()),
                        (b"retry-after", str(RETRY_AFTER_S).encode())],
        })  # fmt: skip
        await send({"type": "http.response.body", "body": body})
