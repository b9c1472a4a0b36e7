"""Writing a live session to the database off the control path.

:class:`SessionRecorder` owns one thread per live session. The runner hands it telemetry
chunks and events without waiting; the recorder encodes each chunk and passes it to the
process's :class:`~app.sessions.chunk_writer.ChunkWriter` (which commits the chunks of all
live sessions together), and writes each event in its own short transaction (synchronous
SQLAlchemy) once the session's earlier chunks are committed, so the database holds a
session's records in the order they happened (an end-of-session summary reads every chunk
before it). An event is announced to the viewers only once it is committed (a viewer never
sees a state the database does not hold). A chunk holds the
samples of at most ``flush_s`` seconds (0.5 s by default), so a crash of the process loses
at most that span plus the write in flight. A failed write (database busy or gone) is kept
and retried before anything newer, so chunks stay in order and nothing is silently lost.

Chunks use the codec of :mod:`app.sessions.telemetry`. A sample whose pose could not be
estimated stores :data:`POSE_MISSING_RAD` for MCP and PIP (the int16 field's minimum, far
outside any joint angle), so outcome measures can tell it from a real pose.
"""

from __future__ import annotations

import json
import logging
import queue
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from sqlalchemy.orm import Session, sessionmaker

from app.db.base import utcnow
from app.db.enums import EventKind, EventPriority, Finger, SessionState
from app.db.models import SessionEvent, TherapySession
from app.sessions.chunk_writer import RETRY_PAUSE_S, ChunkWriter
from app.sessions.states import TERMINAL, TransitionError, check_transition
from app.sessions.telemetry import CHANNELS, CODEC_VERSION, block_from_arrays, encode_block
from device.protocol import scale

log = logging.getLogger(__name__)

POSE_MISSING_RAD = scale.I16_MIN * scale.ANGLE_RAD
"""MCP/PIP stored for a sample without a pose estimate (-6.5536 rad)."""

Row = tuple[float, ...]  # one finger's values in CHANNELS order


@dataclass
class ChunkBuffer:
    """Samples of the chunk being filled (runner thread only)."""

    fingers: tuple[str, ...]
    t_s: list[float] = field(default_factory=list)
    rows: list[list[Row]] = field(default_factory=list)

    def add(self, t_s: float, rows: list[Row]) -> None:
        self.t_s.append(t_s)
        self.rows.append(rows)

    @property
    def span_s(self) -> float:
        return self.t_s[-1] - self.t_s[0] if self.t_s else 0.0

    def take(self) -> tuple[list[float], list[list[Row]]]:
        out = (self.t_s, self.rows)
        self.t_s, self.rows = [], []
        return out


def encode_chunk(fingers: tuple[str, ...], t_s: list[float], rows: list[list[Row]]) -> bytes:
    """The codec payload of one chunk; ``rows[i][k]`` is finger ``k`` of sample ``i``."""
    arr = np.asarray(rows, dtype=float)  # (n, k, channels)
    values = {ch.name: arr[:, :, j] for j, ch in enumerate(CHANNELS)}
    return encode_block(block_from_arrays(fingers, t_s, **values), t_s[0])


@dataclass(frozen=True)
class EventRecord:
    """An event to store; with ``to_state`` it also moves the session's state."""

    kind: EventKind
    message: str
    priority: EventPriority = EventPriority.INFO
    t_s: float | None = None
    finger: Finger | None = None
    data: dict[str, Any] = field(default_factory=dict)
    actor_user_id: int | None = None
    to_state: SessionState | None = None
    reason: str | None = None


Summarize = Callable[[Session, TherapySession], dict[str, Any]]


class SessionRecorder:
    """The writer thread of one live session (see the module doc)."""

    def __init__(
        self,
        session_factory: sessionmaker[Session],
        session_id: int,
        fingers: tuple[str, ...],
        announce: Callable[[str], None],
        summarize: Summarize,
        writer: ChunkWriter,
    ) -> None:
        self.session_factory = session_factory
        self.writer = writer
        self.session_id = session_id
        self.fingers = fingers
        self.announce = announce
        self.summarize = summarize
        self.seq = 0
        self.chunks_written = 0
        self.bytes_written = 0
        self.write_failures = 0
        self._counts_lock = threading.Lock()  # counters above: recorder and writer threads
        self._chunks_in_flight: list[Future[None]] = []
        self._queue: queue.Queue[tuple[str, Any, Future[Any] | None]] = queue.Queue()
        self._thread = threading.Thread(
            target=self._run, name=f"session-{session_id}-recorder", daemon=True
        )
        self._thread.start()

    # --- called by the runner (never waits) -------------------------------------------------

    def chunk(self, t_s: list[float], rows: list[list[Row]]) -> None:
        """Store one chunk of samples (session times ``t_s``)."""
        if t_s:
            self._queue.put(("chunk", (t_s, rows), None))

    def event(self, record: EventRecord) -> Future[Any]:
        """Store an event (and its state change); the future resolves once committed."""
        fut: Future[Any] = Future()
        self._queue.put(("event", record, fut))
        return fut

    def close(self, timeout_s: float = 10.0) -> None:
        """Write what is queued, then end the thread."""
        self._queue.put(("close", None, None))
        self._thread.join(timeout=timeout_s)

    # --- the writer thread ------------------------------------------------------------------

    def _run(self) -> None:
        pending: list[tuple[str, Any, Future[Any] | None]] = []
        while True:
            if not pending:
                pending.append(self._queue.get())
            kind, payload, fut = pending[0]
            if kind == "close":
                self._await_chunks()
                return
            try:
                result: SessionState | None = None
                if kind == "chunk":
                    self._submit_chunk(*payload)
                else:
                    self._await_chunks()
                    result = self._write(payload)
            except Exception as err:  # database busy or gone: keep the item, retry in order
                self._count_failure()
                log.warning("session %s: %s write failed (%s); retrying", self.session_id, kind,
                            err)  # fmt: skip
                if isinstance(payload, EventRecord) and fut is not None and _is_refusal(err):
                    pending.pop(0)
                    fut.set_exception(err)
                    continue
                time.sleep(RETRY_PAUSE_S)
                self._drain_into(pending)
                continue
            pending.pop(0)
            if fut is not None:
                fut.set_result(result)
            self._drain_into(pending)

    def _drain_into(self, pending: list[tuple[str, Any, Future[Any] | None]]) -> None:
        while True:
            try:
                pending.append(self._queue.get_nowait())
            except queue.Empty:
                return

    def _submit_chunk(self, t_s: list[float], rows: list[list[Row]]) -> None:
        payload = encode_chunk(self.fingers, t_s, rows)
        fut = self.writer.submit(
            {"session_id": self.session_id, "seq": self.seq, "t_start_s": t_s[0],
             "t_end_s": t_s[-1], "sample_count": len(t_s), "codec_version": CODEC_VERSION,
             "payload": payload},
            self._count_failure,
        )  # fmt: skip
        self.seq += 1
        fut.add_done_callback(lambda f: self._chunk_done(f, len(payload)))
        self._chunks_in_flight.append(fut)

    def _count_failure(self) -> None:
        with self._counts_lock:
            self.write_failures += 1

    def _chunk_done(self, fut: Future[None], n_bytes: int) -> None:
        if fut.exception() is None:  # a refused chunk was logged by the writer
            with self._counts_lock:
                self.chunks_written += 1
                self.bytes_written += n_bytes

    def _await_chunks(self) -> None:
        """Wait until every chunk handed to the writer is committed (or refused)."""
        for fut in self._chunks_in_flight:
            fut.exception()  # waits; a refusal is the writer's to log
        self._chunks_in_flight.clear()

    def _write(self, rec: EventRecord) -> SessionState:
        with self.session_factory() as db:
            s = db.get(TherapySession, self.session_id)
            if s is None:
                raise LookupError(f"session {self.session_id} no longer exists")
            data = dict(rec.data)
            if rec.to_state is not None:
                check_transition(s.state, rec.to_state)
                data.update({"from": s.state.value, "to": rec.to_state.value})
                now = utcnow()
                if rec.to_state is SessionState.RUNNING and s.started_at is None:
                    s.started_at = now
                s.state = rec.to_state
                if rec.to_state in TERMINAL:
                    s.ended_at = now
                    s.abort_reason = rec.reason if rec.to_state is SessionState.ABORTED else None
                    # Computed while only reading: the database's write lock (one writer at
                    # a time on SQLite) is taken by the commit below, not held meanwhile.
                    with db.no_autoflush:
                        s.summary = safe_summary(self.summarize, db, s)
            ev = SessionEvent(
                session_id=self.session_id,
                t_s=rec.t_s,
                kind=rec.kind,
                priority=rec.priority,
                finger=rec.finger,
                message=rec.message,
                data=data,
                actor_user_id=rec.actor_user_id,
            )
            db.add(ev)
            db.commit()
            state = s.state
            self.announce(event_message(ev, state))
        return state


def safe_summary(summarize: Summarize, db: Session, s: TherapySession) -> dict[str, Any] | None:
    """The outcome record, or None (logged) when the stored data cannot be read: a summary
    must never keep a session from ending."""
    try:
        return summarize(db, s)
    except Exception:
        log.exception("session %s: outcome measures could not be computed", s.id)
        return None


def _is_refusal(err: Exception) -> bool:
    """Errors a retry cannot fix (a refused transition, a deleted session)."""
    return isinstance(err, TransitionError | LookupError)


def event_message(ev: SessionEvent, state: SessionState) -> str:
    """The viewers' JSON of a stored event."""
    return json.dumps(
        {
            "type": "event",
            "id": ev.id,
            "kind": ev.kind.value,
            "priority": ev.priority.value,
            "finger": ev.finger.value if ev.finger else None,
            "t_s": ev.t_s,
            "message": ev.message,
            "data": ev.data,
            "state": state.value,
            "occurred_at": ev.occurred_at.isoformat() if ev.occurred_at else None,
        }
    )
