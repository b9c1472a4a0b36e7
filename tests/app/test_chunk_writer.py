"""The telemetry writer: the chunks of every live session, committed together, in order."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from concurrent.futures import Future
from contextlib import contextmanager

import pytest
from sqlalchemy import Engine, select, text
from sqlalchemy.exc import IntegrityError, OperationalError

from app.db.enums import EventKind
from app.db.models import TelemetryChunk, TherapySession
from app.sessions.chunk_writer import ChunkWriter, WriterClosedError
from app.sessions.persistence import EventRecord, SessionRecorder
from tests.app.conftest import World
from tests.app.factories import ramp_protocol


def _new_sessions(world: World, n: int) -> list[int]:
    with world.db() as db:
        sessions = [TherapySession(patient_id=world.patient_id, protocol=ramp_protocol())
                    for _ in range(n)]  # fmt: skip
        db.add_all(sessions)
        db.commit()
        return [s.id for s in sessions]


def _row(session_id: int, seq: int) -> dict[str, object]:
    return {"session_id": session_id, "seq": seq, "t_start_s": 0.5 * seq,
            "t_end_s": 0.5 * seq + 0.45, "sample_count": 10, "codec_version": 1,
            "payload": bytes([seq % 256]) * 64}  # fmt: skip


@contextmanager
def writes_held(engine: Engine) -> Iterator[None]:
    """Another connection holds the chunk table's write lock until the block ends."""
    with engine.connect() as conn:
        if engine.dialect.name == "sqlite":
            conn.execute(text("DELETE FROM telemetry_chunks WHERE 0"))  # takes the write lock
        else:
            conn.execute(text("LOCK TABLE telemetry_chunks IN EXCLUSIVE MODE"))
        yield
        conn.rollback()


@pytest.fixture
def writer(world: World) -> Iterator[ChunkWriter]:
    w = ChunkWriter(world.app.state.session_factory)
    yield w
    w.close()


def _stored(world: World, session_id: int) -> list[int]:
    with world.db() as db:
        q = select(TelemetryChunk.seq).where(TelemetryChunk.session_id == session_id)
        return list(db.scalars(q.order_by(TelemetryChunk.id)))


def test_chunks_of_many_sessions_are_committed_in_few_transactions_in_order(
    world: World, writer: ChunkWriter
):
    ids = _new_sessions(world, 3)
    with writes_held(world.app.state.engine):
        futs = [writer.submit(_row(sid, seq), lambda: None)
                for seq in range(10) for sid in ids]  # fmt: skip
        time.sleep(0.3)
        assert not any(f.done() for f in futs)  # nothing committed while held
    for f in futs:
        f.result(timeout=10)
    # the first chunk's transaction waited for the lock; the other 29 went in one
    assert writer.chunks_written == 30 and writer.transactions <= 2
    for sid in ids:
        assert _stored(world, sid) == list(range(10))


def test_a_refused_chunk_fails_alone_and_the_other_sessions_are_written(
    world: World, writer: ChunkWriter
):
    (sid,) = _new_sessions(world, 1)
    with writes_held(world.app.state.engine):
        first = writer.submit(_row(sid, 0), lambda: None)
        refused = writer.submit(_row(10**9, 0), lambda: None)  # no such session
        after = writer.submit(_row(sid, 1), lambda: None)
    first.result(timeout=10)
    after.result(timeout=10)
    with pytest.raises(IntegrityError):
        refused.result(timeout=10)
    assert _stored(world, sid) == [0, 1]


def test_a_busy_database_is_retried_in_order_and_counted(
    world: World, writer: ChunkWriter, monkeypatch: pytest.MonkeyPatch
):
    (sid,) = _new_sessions(world, 1)
    real_write = writer._write
    attempts: list[int] = []

    def busy_twice(batch: list) -> None:
        attempts.append(len(batch))
        if len(attempts) <= 2:
            raise OperationalError("INSERT", {}, Exception("database is locked"))
        real_write(batch)

    monkeypatch.setattr(writer, "_write", busy_twice)
    failures: list[int] = []

    def count_failure() -> None:  # one recorder's counter (a bound method in the service)
        failures.append(1)

    futs: list[Future[None]] = [writer.submit(_row(sid, seq), count_failure)
                                for seq in range(5)]  # fmt: skip
    for f in futs:
        f.result(timeout=10)
    assert len(attempts) >= 3 and len(failures) == 2  # counted once per failed batch
    assert _stored(world, sid) == list(range(5))


def test_close_writes_what_is_queued(world: World, writer: ChunkWriter):
    (sid,) = _new_sessions(world, 1)
    futs = [writer.submit(_row(sid, seq), lambda: None) for seq in range(20)]
    writer.close()
    assert all(f.done() and f.exception() is None for f in futs)
    assert _stored(world, sid) == list(range(20))


def test_a_value_the_database_cannot_store_fails_alone(world: World, writer: ChunkWriter):
    (sid,) = _new_sessions(world, 1)
    with writes_held(world.app.state.engine):
        good = writer.submit(_row(sid, 0), lambda: None)
        bad = writer.submit({**_row(sid, 1), "payload": object()}, lambda: None)
        after = writer.submit(_row(sid, 2), lambda: None)
    good.result(timeout=10)
    after.result(timeout=10)
    assert bad.exception(timeout=10) is not None
    assert _stored(world, sid) == [0, 2]


def test_after_close_chunks_are_refused_and_a_dead_database_is_given_up(
    world: World, monkeypatch: pytest.MonkeyPatch
):
    (sid,) = _new_sessions(world, 1)
    writer = ChunkWriter(world.app.state.session_factory)

    def down(batch: list) -> None:
        raise OperationalError("INSERT", {}, Exception("connection refused"))

    monkeypatch.setattr(writer, "_write", down)
    queued = [writer.submit(_row(sid, seq), lambda: None) for seq in range(3)]
    t0 = time.monotonic()
    writer.close(timeout_s=0.5)
    assert time.monotonic() - t0 < 3.0
    for f in queued:
        assert isinstance(f.exception(timeout=1), WriterClosedError)
    late = writer.submit(_row(sid, 3), lambda: None)
    assert isinstance(late.exception(timeout=1), WriterClosedError)


def test_a_sessions_event_is_committed_after_its_earlier_chunks(
    world: World, writer: ChunkWriter, monkeypatch: pytest.MonkeyPatch
):
    """The recorder waits for its chunks before an event (a final summary reads them all)."""
    (sid,) = _new_sessions(world, 1)
    gate = threading.Event()
    real_write = writer._write

    def slow(batch: list) -> None:
        gate.wait(10)
        real_write(batch)

    monkeypatch.setattr(writer, "_write", slow)
    rec = SessionRecorder(world.app.state.session_factory, sid, ("index",), lambda _m: None,
                          lambda db, s: {}, writer)  # fmt: skip
    try:
        rec.chunk([0.0, 0.05], [[(1.0,) * 10], [(2.0,) * 10]])
        ev = rec.event(EventRecord(EventKind.NOTE, "after the chunk", t_s=0.1))
        time.sleep(0.3)
        assert not ev.done()  # held behind the chunk that is not committed yet
        gate.set()
        ev.result(timeout=10)
        assert _stored(world, sid) == [0] and rec.chunks_written == 1
    finally:
        gate.set()
        rec.close()
