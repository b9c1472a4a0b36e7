"""Liveness of the service's control path: the event loop's and each motor path's progress.

The board's own watchdog (0.25 s, `sec:board`) sees only the driver's heartbeat thread,
which keeps running while the rest of the service is stuck. What must stop the fingers is
a stall of what *controls* them or of what lets a person stop them:

* the **event loop**, which serves every e-stop (REST and WebSocket) and every viewer:
  :class:`LoopMonitor` is a task on the loop that stamps itself every
  :data:`LOOP_STAMP_S` and logs when it was scheduled late by more than
  :data:`LOOP_LAG_LOG_S` (a blocking call on the loop);
* the **session runner** (or any other motor path): it stamps :meth:`ControlGuard.progress`
  on every wake-up of its thread (at least every 50 ms, telemetry or not).

A :class:`ControlGuard` is the probe the driver asks at every heartbeat check
(``Device.guard``, 25 ms): a runner stamp older than ``stall_s`` or a loop stamp older
than ``loop_stall_s`` (both 0.2 s: above a collector pause or a wake-up that waited for
the interpreter lock under load, below what keeps stall to PWM 0 under 0.3 s) is a stall,
and the driver then withholds heartbeats and emergency-stops the board at once. Stall to
PWM 0 is therefore at most the threshold + 25 ms + one control period, plus the link's
latency; a process frozen as a whole (the heartbeat thread too) is stopped by the board's
watchdog 0.25 s after its last heartbeat (at most 50 ms before the freeze).
``docs/safety.md``, "Host stall guard".

Wall time (``time.monotonic``), seconds.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time

log = logging.getLogger(__name__)

LOOP_STAMP_S = 0.02  # the loop monitor's period
LOOP_LAG_LOG_S = 0.05  # a wake-up later than this is logged as a blocked loop
LOG_EVERY_S = 1.0  # at most one such log line per second
DEFAULT_STALL_S = 0.2  # a motor path without progress for this long is stalled
DEFAULT_LOOP_STALL_S = 0.2  # the event loop likewise


class LoopMonitor:
    """Stamps the event loop's progress (see the module doc) and keeps its lag figures."""

    def __init__(self, period_s: float = LOOP_STAMP_S, lag_log_s: float = LOOP_LAG_LOG_S) -> None:
        self.period_s = period_s
        self.lag_log_s = lag_log_s
        self.stamp = time.monotonic()
        self.max_lag_s = 0.0
        self.late_wakeups = 0  # wake-ups later than lag_log_s
        self._logged_at = -LOG_EVERY_S
        self._task: asyncio.Task[None] | None = None

    def start(self) -> None:
        """Start stamping on the running loop (call from a coroutine on it)."""
        self.stamp = time.monotonic()
        self._task = asyncio.get_running_loop().create_task(self._run(), name="loop-monitor")

    async def stop(self) -> None:
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
            self._task = None

    @property
    def running(self) -> bool:
        return self._task is not None and not self._task.done()

    def age_s(self) -> float:
        """Seconds since the loop last ran the monitor."""
        return time.monotonic() - self.stamp

    async def _run(self) -> None:
        while True:
            await asyncio.sleep(self.period_s)
            now = time.monotonic()
            lag = now - self.stamp - self.period_s
            self.stamp = now
            if lag > self.max_lag_s:
                self.max_lag_s = lag
            if lag > self.lag_log_s:
                self.late_wakeups += 1
                if now - self._logged_at >= LOG_EVERY_S:  # a busy loop must not flood the log
                    self._logged_at = now
                    log.warning("event loop blocked: the monitor woke %.0f ms late (%d late "
                                "wake-ups so far)", lag * 1e3, self.late_wakeups)  # fmt: skip


class ControlGuard:
    """The driver's probe for one motor path (``Device.guard``): ``None`` while the path and
    the event loop made progress within ``stall_s``, else the reason.

    ``own_progress`` false: the path has no thread of its own to stamp (a calibration hold
    between requests), only the loop counts."""

    def __init__(
        self,
        what: str,
        loop: LoopMonitor | None,
        stall_s: float = DEFAULT_STALL_S,
        *,
        loop_stall_s: float = DEFAULT_LOOP_STALL_S,
        own_progress: bool = True,
    ) -> None:
        self.what = what
        self.loop = loop
        self.stall_s = stall_s
        self.loop_stall_s = loop_stall_s
        self.own_progress = own_progress
        self.stamp = time.monotonic()

    def progress(self) -> None:
        """The path made progress now."""
        self.stamp = time.monotonic()

    def __call__(self) -> str | None:
        now = time.monotonic()
        if self.own_progress and now - self.stamp > self.stall_s:
            return f"the {self.what} made no progress for {now - self.stamp:.2f} s"
        if self.loop is not None and now - self.loop.stamp > self.loop_stall_s:
            return f"the service's event loop made no progress for {now - self.loop.stamp:.2f} s"
        return None
