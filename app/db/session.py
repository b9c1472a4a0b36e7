"""Engine and session factory.

SQLite connections get foreign keys on, WAL journaling (readers never block the writer) and
a busy timeout; :func:`ensure_database_folder` creates the file's folder (the migration
step calls it before the first connection).

SQLite has one writer at a time. When a second connection wants to write, SQLite's busy
handler makes it sleep in growing steps (1, 2, 5, 10 ... 100 ms) and retry, so under
concurrent requests a write that waited for a 2 ms transaction can come back 50-300 ms
later. Within this process the writers of one database file therefore queue on a Python
lock instead (:class:`_WriterConnection`): taken before a connection's first INSERT,
UPDATE or DELETE, released when its transaction commits or rolls back, so the next writer
starts the moment the previous one is done. Other processes still meet the busy timeout.
"""

from __future__ import annotations

import sqlite3
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from sqlalchemy import Engine, create_engine, event
from sqlalchemy.engine import make_url
from sqlalchemy.orm import Session, sessionmaker

SQLITE_BUSY_TIMEOUT_MS = 10_000


_WRITE_VERBS = ("INSERT", "UPDATE", "DELETE", "REPLACE")
_WRITER_LOCKS: dict[str, threading.Lock] = {}
_WRITER_LOCKS_GUARD = threading.Lock()


def _writer_lock(database: str) -> threading.Lock:
    """The process-wide writer lock of one SQLite file (one per resolved path)."""
    key = str(Path(database).resolve()) if database and database != ":memory:" else database
    with _WRITER_LOCKS_GUARD:
        return _WRITER_LOCKS.setdefault(key, threading.Lock())


class _WriterCursor(sqlite3.Cursor):
    """A cursor whose first write statement of a transaction takes the writer lock."""

    connection: _WriterConnection

    def execute(self, sql: str, parameters: Any = (), /) -> sqlite3.Cursor:
        self.connection._before(sql)
        try:
            return super().execute(sql, parameters)
        finally:
            self.connection._after()

    def executemany(self, sql: str, seq_of_parameters: Any, /) -> sqlite3.Cursor:
        self.connection._before(sql)
        try:
            return super().executemany(sql, seq_of_parameters)
        finally:
            self.connection._after()


class _WriterConnection(sqlite3.Connection):
    """sqlite3 connection that holds its file's writer lock from its first write statement
    until commit, rollback or close (so in-process writers queue without busy sleeps)."""

    writer_lock: threading.Lock
    lock_timeout_s: float
    holds_lock: bool = False

    def cursor(self, factory: Any = None) -> sqlite3.Cursor:  # type: ignore[override]
        return super().cursor(factory or _WriterCursor)

    def _before(self, sql: str) -> None:
        if not self.holds_lock and sql.lstrip()[:7].upper().startswith(_WRITE_VERBS):
            # On timeout go on without it: SQLite's own busy timeout still applies.
            self.holds_lock = self.writer_lock.acquire(timeout=self.lock_timeout_s)

    def _after(self) -> None:
        if self.holds_lock and not self.in_transaction:  # autocommit write, or it failed
            self._release()

    def _release(self) -> None:
        if self.holds_lock:
            self.holds_lock = False
            self.writer_lock.release()

    def commit(self) -> None:
        try:
            super().commit()
        finally:
            self._release()

    def rollback(self) -> None:
        try:
            super().rollback()
        finally:
            self._release()

    def close(self) -> None:
        try:
            super().close()
        finally:
            self._release()


def _sqlite_pragmas(dbapi_conn: Any, _record: Any) -> None:
    cur = dbapi_conn.cursor()
    cur.execute("PRAGMA foreign_keys=ON")
    cur.execute("PRAGMA journal_mode=WAL")
    cur.execute("PRAGMA synchronous=NORMAL")
    cur.execute(f"PRAGMA busy_timeout={SQLITE_BUSY_TIMEOUT_MS}")
    cur.close()


def _bind_writer_lock(dbapi_conn: Any, lock: threading.Lock) -> None:
    if isinstance(dbapi_conn, _WriterConnection):
        dbapi_conn.writer_lock = lock
        dbapi_conn.lock_timeout_s = SQLITE_BUSY_TIMEOUT_MS / 1e3


def ensure_database_folder(database_url: str) -> None:
    """Create the folder of an SQLite file (nothing to do for a server database)."""
    url = make_url(database_url)
    if url.get_backend_name() == "sqlite" and url.database and url.database != ":memory:":
        Path(url.database).parent.mkdir(parents=True, exist_ok=True)


def make_engine(database_url: str, **pool_options: Any) -> Engine:
    """An engine for ``database_url`` (SQLite file or PostgreSQL); connects lazily.
    ``pool_options`` (``pool_size``, ``max_overflow``, ``pool_timeout`` s) go to the pool."""
    url = make_url(database_url)
    if url.get_backend_name() == "sqlite":
        engine = create_engine(
            url,
            connect_args={"check_same_thread": False, "factory": _WriterConnection},
            **pool_options,
        )
        lock = _writer_lock(url.database or "")
        event.listen(engine, "connect", lambda conn, _rec: _bind_writer_lock(conn, lock))
        event.listen(engine, "connect", _sqlite_pragmas)
        return engine
    return create_engine(url, pool_pre_ping=True, **pool_options)


def make_session_factory(engine: Engine) -> sessionmaker[Session]:
    """Sessions that never autocommit and keep loaded objects usable after commit."""
    return sessionmaker(engine, expire_on_commit=False)


def session_scope(factory: sessionmaker[Session]) -> Iterator[Session]:
    """Yield one session and close it (the request's unit of work commits explicitly)."""
    with factory() as session:
        yield session
