"""Limit/offset pagination: every list endpoint answers a :class:`Page` with the total."""

from __future__ import annotations

import weakref
from typing import Annotated, Any, Generic, TypeVar

from fastapi import Depends, Query
from pydantic import BaseModel, Field
from sqlalchemy import Integer, Select, bindparam, func, select
from sqlalchemy.orm import Session

from app.schemas.common import DB_ID_MAX

MAX_LIMIT = 200
MAX_OFFSET = DB_ID_MAX  # bound as a 32-bit integer on PostgreSQL
T = TypeVar("T")


class PageParams(BaseModel):
    """Which slice of a list to return."""

    limit: int = Field(50, ge=1, le=MAX_LIMIT)
    offset: int = Field(0, ge=0, le=MAX_OFFSET)


async def page_params(
    limit: Annotated[int, Query(ge=1, le=MAX_LIMIT, description="items per page")] = 50,
    offset: Annotated[int, Query(ge=0, le=MAX_OFFSET, description="items to skip")] = 0,
) -> PageParams:
    return PageParams(limit=limit, offset=offset)


Paging = Annotated[PageParams, Depends(page_params)]


class Page(BaseModel, Generic[T]):
    """One page of a list and the total number of items matching the query."""

    items: list[T]
    total: int
    limit: int
    offset: int


def fetch_page(db: Session, stmt: Select[Any], params: PageParams) -> tuple[list[Any], int]:
    """Run ``stmt`` (which must have an ORDER BY) for one page; returns the first column of
    each row (the ORM objects of a ``select(Model)``) and the total.

    One query: the total rides along as ``COUNT(*) OVER ()`` (SQLite >= 3.25, PostgreSQL);
    a separate count runs only for a page past the end (no row to carry it)."""
    rows, total = _run_page(db, stmt, _paged(stmt), params, {})
    return [r[0] for r in rows], total


def fetch_page_rows(
    db: Session, stmt: Select[Any], params: PageParams, binds: dict[str, Any] | None = None
) -> tuple[list[Any], int]:
    """Like :func:`fetch_page` for a statement built once (module level) and run often:
    whole rows (``stmt``'s columns, then ``_total``); ``binds`` are the values of ``stmt``'s
    bind parameters. Its paged form is built once too (limit and offset are bound)."""
    paged = _PAGED.get(stmt)
    if paged is None:
        paged = _PAGED[stmt] = _paged(stmt)
    return _run_page(db, stmt, paged, params, binds or {})


_PAGED: weakref.WeakKeyDictionary[Select[Any], Select[Any]] = weakref.WeakKeyDictionary()


def _paged(stmt: Select[Any]) -> Select[Any]:
    """``stmt`` with the window total and bound LIMIT / OFFSET."""
    return (
        stmt.add_columns(func.count().over().label("_total"))
        .limit(bindparam("_limit", type_=Integer))
        .offset(bindparam("_offset", type_=Integer))
    )


def _run_page(
    db: Session, stmt: Select[Any], paged: Select[Any], params: PageParams, binds: dict[str, Any]
) -> tuple[list[Any], int]:
    values = {**binds, "_limit": params.limit, "_offset": params.offset}
    rows = db.execute(paged, values).all()
    if not rows:
        return [], 0 if params.offset == 0 else count_rows(db, stmt, binds)
    return rows, int(rows[0][-1])


def count_rows(db: Session, stmt: Select[Any], binds: dict[str, Any] | None = None) -> int:
    """The number of rows ``stmt`` selects."""
    counted = select(func.count()).select_from(stmt.order_by(None).subquery())
    return db.scalar(counted, binds or {}) or 0
