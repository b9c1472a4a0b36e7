"""One writer of every live session's telemetry chunks: many chunks per transaction.

Each live session's recorder encodes its chunks and hands them here; one thread writes what
has arrived since its last commit in one transaction (one multi-row INSERT). With N live
sessions the database sees about two short transactions per second in all instead of 2 N
(one per 0.5 s chunk per session), and the telemetry of all sessions holds one pooled
connection, not one per session: at 30 sessions on SQLite the per-session writers held
every connection of the pool (5 + 10 overflow) waiting for the single writer lock, and
API requests waited 30 s for a connection (docs/service-design.md, "Telemetry group
commit"). A chunk is committed as soon as the transaction before it ends (nothing waits
to fill a batch), so a crash loses what it lost before: the chunk being filled and the
write in flight.

Failures: a batch that fails for a reason a retry can fix (database busy or unreachable)
is retried, in order, with what arrived meanwhile; each recorder in it counts the failure.
A batch refused by an integrity constraint (a session deleted while live) is written chunk
by chunk, and only the refused chunks' futures fail, so one session's problem never holds
back the telemetry of the others.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass
from typing import Any

from sqlalchemy import insert
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, sessionmaker

from app.db.models import TelemetryChunk

log = logging.getLogger(__name__)

RETRY_PAUSE_S = 0.2
MAX_BATCH = 500  # chunks per transaction (250 sessions' 0.5 s chunks)


@dataclass
class PendingChunk:
    """One encoded chunk, its row values, and whom to tell."""

    row: dict[str, Any]  # TelemetryChunk columns
    done: Future[None]
    on_failure: Callable[[], None]  # the recorder counts a failed attempt


class ChunkWriter:
    """The thread that writes chunks submitted by every session's recorder (module doc)."""

    def __init__(self, session_factory: sessionmaker[Session]) -> None:
        self.session_factory = session_factory
        self.transactions = 0
        self.chunks_written = 0
        self._queue: queue.Queue[PendingChunk | None] = queue.Queue()
        self._thread = threading.Thread(target=self._run, name="chunk-writer", daemon=True)
        self._thread.start()

    def submit(self, row: dict[str, Any], on_failure: Callable[[], None]) -> Future[None]:
        """Queue one chunk (``TelemetryChunk`` column values); the future resolves once it is
        committed, or fails with the integrity error that refused it."""
        fut: Future[None] = Future()
        self._queue.put(PendingChunk(row, fut, on_failure))
        return fut

    def close(self, timeout_s: float = 10.0) -> None:
        """Write what is queued, then end the thread."""
        self._queue.put(None)
        self._thread.join(timeout=timeout_s)

    def _run(self) -> None:
        batch: list[PendingChunk] = []
        closing = False
        while True:
            if not batch:
                item = self._queue.get()
                if item is None:
                    return
                batch.append(item)
            closing = self._drain_into(batch) or closing
            try:
                self._write(batch)
                for p in batch:
                    p.done.set_result(None)
                batch = []
            except IntegrityError:
                batch = self._write_one_by_one(batch)
            except Exception as err:  # busy, locked, unreachable: retry the batch in order
                log.warning("telemetry write of %d chunks failed (%s); retrying", len(batch),
                            err)  # fmt: skip
            if batch:
                for failed in dict.fromkeys(p.on_failure for p in batch):  # once per recorder
                    failed()
                time.sleep(RETRY_PAUSE_S)
            elif closing:
                return

    def _drain_into(self, batch: list[PendingChunk]) -> bool:
        """Add what is queued (up to :data:`MAX_BATCH`); True if ``close`` was asked."""
        while len(batch) < MAX_BATCH:
            try:
                item = self._queue.get_nowait()
            except queue.Empty:
                return False
            if item is None:
                return True
            batch.append(item)
        return False

    def _write(self, batch: list[PendingChunk]) -> None:
        with self.session_factory() as db:
            db.execute(insert(TelemetryChunk), [p.row for p in batch])
            db.commit()
        self.transactions += 1
        self.chunks_written += len(batch)

    def _write_one_by_one(self, batch: list[PendingChunk]) -> list[PendingChunk]:
        """Write each chunk alone, failing only the refused ones; what a transient error
        left unwritten is returned (to retry)."""
        for k, p in enumerate(batch):
            try:
                self._write([p])
            except IntegrityError as err:
                log.error("session %s: telemetry chunk %s refused by the database (%s)",
                          p.row["session_id"], p.row["seq"], err.orig)  # fmt: skip
                p.done.set_exception(err)
            except Exception as err:
                log.warning("telemetry write failed (%s); retrying", err)
                return batch[k:]
            else:
                p.done.set_result(None)
        return []
