"""In-process SQLite writers queue on a lock instead of SQLite's sleeping busy handler.

SQLite's busy handler retries a blocked write after 1, 2, 5, 10, 15, 20, 25, 25, 25, 50, 50,
100 ms (cumulative 228 ms, then 328 ms): a writer blocked 230 ms wakes about 100 ms after
the lock was freed. With the writer lock it starts as soon as the first commits.
"""

from __future__ import annotations

import threading
import time

from sqlalchemy import text

from app.db.session import make_engine


def _engine(tmp_path):
    engine = make_engine(f"sqlite:///{tmp_path / 'w.db'}")
    with engine.begin() as conn:
        conn.exec_driver_sql("CREATE TABLE t (x INTEGER)")
    return engine


def test_a_write_transaction_holds_the_writer_lock_until_commit_or_rollback(tmp_path):
    engine = _engine(tmp_path)
    try:
        with engine.connect() as conn:
            raw = conn.connection.dbapi_connection
            conn.execute(text("SELECT count(*) FROM t"))
            assert not raw.writer_lock.locked()  # reads take no lock
            conn.execute(text("INSERT INTO t VALUES (1)"))
            assert raw.holds_lock and raw.writer_lock.locked()
            conn.commit()
            assert not raw.writer_lock.locked()
            conn.execute(text("INSERT INTO t VALUES (2)"))
            conn.rollback()
            assert not raw.writer_lock.locked()
            assert conn.scalar(text("SELECT count(*) FROM t")) == 1
    finally:
        engine.dispose()


def _lateness_ms(engine, hold_s: float) -> float:
    """How long after the first writer's commit a second, blocked writer finished (ms)."""
    first_holds, committed_at, second_done_at = threading.Event(), [0.0], [0.0]

    def first() -> None:
        with engine.connect() as conn:
            conn.execute(text("INSERT INTO t VALUES (1)"))
            first_holds.set()
            time.sleep(hold_s)
            conn.commit()
            committed_at[0] = time.perf_counter()

    def second() -> None:
        first_holds.wait()
        time.sleep(0.05)
        with engine.connect() as conn:
            conn.execute(text("INSERT INTO t VALUES (2)"))
            conn.commit()
        second_done_at[0] = time.perf_counter()

    threads = [threading.Thread(target=first), threading.Thread(target=second)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=20)
    return 1e3 * (second_done_at[0] - committed_at[0])


def test_a_second_writer_starts_as_soon_as_the_first_commits(tmp_path):
    """Blocked 110-360 ms (across the busy handler's 50 and 100 ms retry gaps), the second
    writer always finishes within 30 ms of the commit (without the lock: up to ~100 ms)."""
    engine = _engine(tmp_path)
    try:
        late = [_lateness_ms(engine, hold) for hold in (0.16, 0.21, 0.26, 0.31, 0.36, 0.41)]
        assert all(0.0 < ms < 30.0 for ms in late), f"ms after the commit: {late}"
        with engine.connect() as conn:
            assert conn.scalar(text("SELECT count(*) FROM t")) == 12
    finally:
        engine.dispose()
