"""Which database errors are transient (a retry can pass), on real SQLite and PostgreSQL errors."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest
from sqlalchemy import create_engine, text
from sqlalchemy.exc import DBAPIError

from app.db.errors import is_transient
from app.db.session import make_engine


def _error_of(engine, sql: str) -> DBAPIError:
    with pytest.raises(DBAPIError) as info, engine.connect() as conn:
        conn.execute(text(sql))
    return info.value


def test_sqlite_locked_is_transient_and_a_missing_table_is_not(tmp_path: Path):
    path = tmp_path / "x.db"
    sqlite3.connect(path).execute("CREATE TABLE t (x INTEGER)").connection.commit()
    holder = sqlite3.connect(path, isolation_level=None)
    holder.execute("BEGIN IMMEDIATE")  # another process's writer holds the file
    engine = create_engine(f"sqlite:///{path}", connect_args={"timeout": 0.05})
    try:
        locked = _error_of(engine, "INSERT INTO t VALUES (1)")
        assert "locked" in str(locked) and is_transient(locked)
        missing = _error_of(engine, "SELECT * FROM no_such_table")
        assert not is_transient(missing)  # a schema fault, not a busy database
    finally:
        holder.rollback()
        engine.dispose()


def test_an_exhausted_pool_is_transient(tmp_path: Path):
    engine = make_engine(f"sqlite:///{tmp_path / 'p.db'}", pool_size=1, max_overflow=0,
                         pool_timeout=0.1)  # fmt: skip
    with engine.connect(), pytest.raises(Exception) as info, engine.connect():
        pass
    assert is_transient(info.value)
    engine.dispose()


def test_postgresql_unreachable_is_transient_and_a_missing_table_is_not(pg_server_url: str):
    engine = create_engine(pg_server_url)
    try:
        missing = _error_of(engine, "SELECT * FROM no_such_table")
        assert not is_transient(missing)
    finally:
        engine.dispose()
    down = create_engine("postgresql+psycopg://postgres@127.0.0.1:1/none",
                         connect_args={"connect_timeout": 2})  # fmt: skip
    with pytest.raises(DBAPIError) as info, down.connect():
        pass
    assert is_transient(info.value)


def test_a_value_the_driver_cannot_bind_is_not_transient(tmp_path: Path):
    engine = create_engine(f"sqlite:///{tmp_path / 'b.db'}")
    with engine.begin() as conn:
        conn.execute(text("CREATE TABLE t (x BLOB)"))
    with pytest.raises(DBAPIError) as info, engine.begin() as conn:
        conn.execute(text("INSERT INTO t VALUES (:x)"), {"x": object()})
    assert not is_transient(info.value)
    engine.dispose()
