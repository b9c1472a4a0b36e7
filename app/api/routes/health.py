"""Liveness and database readiness (public)."""

from __future__ import annotations

from fastapi import APIRouter
from fastapi.concurrency import run_in_threadpool
from pydantic import BaseModel
from sqlalchemy import text

from app.api.deps import Db

router = APIRouter(tags=["health"])


class Health(BaseModel):
    status: str
    database: str


@router.get("/health", response_model=Health)
async def health(db: Db) -> Health:
    """``ok`` when the service answers and its database runs a query. Never waits for a
    turn (admission control exempts it) and takes one worker-thread hop (the query and the
    connection's return)."""

    def ping() -> str:
        db.execute(text("SELECT 1"))
        db.rollback()  # the connection back to the pool here, not on the loop
        return db.get_bind().dialect.name

    return Health(status="ok", database=await run_in_threadpool(ping))
