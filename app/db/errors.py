"""Which database errors a later retry can get past (busy, locked, unreachable, overloaded).

A transient error says nothing about the statement: the same write may succeed in a moment
(the API answers 503 with Retry-After; the telemetry writer retries in order). Any other
error (a missing table, a constraint, a value the driver cannot bind) will fail again the
same way and is a fault to report, not to wait out.
"""

from __future__ import annotations

import sqlite3

from sqlalchemy.exc import DBAPIError, OperationalError
from sqlalchemy.exc import TimeoutError as PoolTimeoutError

# SQLite primary result codes (``sqlite3.Error.sqlite_errorname``) a retry can pass
_SQLITE_TRANSIENT = ("SQLITE_BUSY", "SQLITE_LOCKED", "SQLITE_CANTOPEN", "SQLITE_IOERR",
                     "SQLITE_FULL", "SQLITE_PROTOCOL")  # fmt: skip
# PostgreSQL SQLSTATE classes / codes: connection exception, insufficient resources,
# operator intervention (shutdown, crash recovery), serialization failure, deadlock,
# lock not available
_PG_TRANSIENT_PREFIXES = ("08", "53", "57P", "40001", "40P01", "55P03")


def is_transient(exc: BaseException) -> bool:
    """True when ``exc`` is a database error a retry can get past (see the module doc)."""
    if isinstance(exc, PoolTimeoutError):
        return True  # every pooled connection busy for the pool's timeout
    if not isinstance(exc, DBAPIError):
        return False
    if exc.connection_invalidated:
        return True
    orig = exc.orig
    if isinstance(orig, sqlite3.Error):
        name = getattr(orig, "sqlite_errorname", "") or ""
        return name.startswith(_SQLITE_TRANSIENT)
    sqlstate = getattr(orig, "sqlstate", None)
    if sqlstate:
        return str(sqlstate).startswith(_PG_TRANSIENT_PREFIXES)
    # a server driver's operational error without a SQLSTATE: the connection itself failed
    return isinstance(exc, OperationalError)
