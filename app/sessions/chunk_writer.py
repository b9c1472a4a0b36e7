"""One writer of every live session's telemetry chunks: many chunks per transaction.

Each live session's recorder encodes its chunks and hands them here; one thread writes what
has arrived since its last commit in one transaction (one INSERT statement executed for all
the rows). With N live sessions the database sees about two short transactions per second
in all instead of 2 N (one per 0.5 s chunk per session), and the telemetry of all sessions
holds one pooled connection, not one per session: at 30 sessions on SQLite the per-session
writers held every connection of the pool (5 + 10 overflow) waiting for the single writer
lock, and API requests waited 30 s for a connection (docs/service-design.md, "Telemetry
group commit"). A chunk is committed as soon as the transaction before it ends (nothing
waits to fill a batch), so a crash loses what it lost before: the chunk being filled and
the write in flight.

Failures: a batch that fails for a reason a retry can pass (:func:`app.db.errors.
is_transient`: database busy, locked, unreachable) is retried, in order, with what arrived
meanwhile; each recorder in it counts the failure. A batch that fails otherwise (a chunk
refused by a constraint, e.g. its session deleted while live, or a value the driver cannot
store) is written chunk by chunk, and only the refused chunks' futures fail, so one
session's problem never holds back the telemetry of the others. After :meth:`close` new
chunks are refused at once; what was queued before is written for up to the close's
timeout, then failed (and logged) if the database still refuses it.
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

from sqlalchemy import insert, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, sessionmaker

from app.db.errors import is_transient
from app.db.models import TelemetryChunk

log = logging.getLogger(__name__)

RETRY_PAUSE_S = 0.2
RETRY_LOG_EVERY_S = 30.0  # a lasting outage is logged when it starts, then this often
MAX_BATCH = 500  # chunks per transaction (250 sessions' 0.5 s chunks)


class WriterClosedError(RuntimeError):
    """The telemetry writer was closed; the chunk was not stored."""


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
        self._submit_lock = threading.Lock()
        self._closed = False
        self._give_up_at: float | None = None  # set by close()
        self._failing_since: float | None = None
        self._last_failure_log = 0.0
        self._thread = threading.Thread(target=self._run, name="chunk-writer", daemon=True)
        self._thread.start()

    def submit(self, row: dict[str, Any], on_failure: Callable[[], None]) -> Future[None]:
        """Queue one chunk (``TelemetryChunk`` column values); the future resolves once it is
        committed, or fails with the error that refused it (:class:`WriterClosedError` once
        the writer is closed)."""
        fut: Future[None] = Future()
        with self._submit_lock:
            if self._closed:
                log.error("session %s: telemetry chunk %s not stored: the writer is closed",
                          row.get("session_id"), row.get("seq"))  # fmt: skip
                fut.set_exception(WriterClosedError("the telemetry writer is closed"))
                return fut
            self._queue.put(PendingChunk(row, fut, on_failure))
        return fut

    def close(self, timeout_s: float = 10.0) -> None:
        """Refuse new chunks, write what is queued (for up to ``timeout_s`` if the database
        refuses it meanwhile), then end the thread."""
        with self._submit_lock:
            if self._closed:
                return
            self._closed = True
            self._give_up_at = time.monotonic() + timeout_s
            self._queue.put(None)
        self._thread.join(timeout=timeout_s + 2 * RETRY_PAUSE_S)

    # --- the writer thread ------------------------------------------------------------------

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
                self._resolve(batch)
                batch = []
            except Exception as err:
                if is_transient(err):
                    self._log_failure(len(batch), err)
                else:  # a chunk the database refuses: find it, write the others
                    batch = self._write_one_by_one(batch)
            if batch:
                for failed in dict.fromkeys(p.on_failure for p in batch):  # once per recorder
                    failed()
                if self._gave_up(batch):
                    return
                time.sleep(RETRY_PAUSE_S)
            elif closing:
                return

    def _drain_into(self, batch: list[PendingChunk], limit: float = MAX_BATCH) -> bool:
        """Add what is queued (up to ``limit`` in all, :data:`MAX_BATCH` by default); True if
        ``close`` was asked (its marker is the last item ever queued)."""
        while len(batch) < limit:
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

    def _resolve(self, batch: list[PendingChunk]) -> None:
        if self._failing_since is not None:
            log.warning("telemetry writes resumed after %.1f s of failures",
                        time.monotonic() - self._failing_since)  # fmt: skip
            self._failing_since = None
        for p in batch:
            p.done.set_result(None)

    def _write_one_by_one(self, batch: list[PendingChunk]) -> list[PendingChunk]:
        """Write each chunk alone, failing only the refused ones; what a transient error
        left unwritten is returned (to retry)."""
        for k, p in enumerate(batch):
            try:
                self._write([p])
            except Exception as err:
                if is_transient(err):
                    self._log_failure(len(batch) - k, err)
                    return batch[k:]
                if isinstance(err, IntegrityError) and self._stored(p):
                    # a commit reported as failed (connection lost) that the server kept
                    p.done.set_result(None)
                    continue
                log.error("session %s: telemetry chunk %s refused by the database: %s",
                          p.row["session_id"], p.row["seq"], err)  # fmt: skip
                p.done.set_exception(err)
            else:
                self._resolve([p])
        return []

    def _stored(self, p: PendingChunk) -> bool:
        try:
            with self.session_factory() as db:
                q = select(TelemetryChunk.payload).where(
                    TelemetryChunk.session_id == p.row["session_id"],
                    TelemetryChunk.seq == p.row["seq"],
                )
                return db.scalar(q) == p.row["payload"]
        except Exception:
            return False

    def _log_failure(self, n: int, err: Exception) -> None:
        now = time.monotonic()
        if self._failing_since is None:
            self._failing_since = now
        elif now - self._last_failure_log < RETRY_LOG_EVERY_S:
            return
        self._last_failure_log = now
        log.warning("telemetry write of %d chunks failed (%s); retrying every %g s", n, err,
                    RETRY_PAUSE_S)  # fmt: skip

    def _gave_up(self, batch: list[PendingChunk]) -> bool:
        """After close's timeout: fail what is still unwritten (logged); True if so."""
        if self._give_up_at is None or time.monotonic() < self._give_up_at:
            return False
        rest = list(batch)
        self._drain_into(rest, limit=float("inf"))
        sessions = sorted({p.row["session_id"] for p in rest})
        log.error("telemetry writer closed with %d chunks unwritten (sessions %s): the "
                  "database kept refusing them", len(rest), sessions)  # fmt: skip
        for p in rest:
            p.done.set_exception(WriterClosedError("not written before the writer closed"))
        return True
