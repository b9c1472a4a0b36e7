"""Requests and answers of live session control, e-stop and the live view."""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, Field

from app.db.enums import SessionState
from app.schemas.common import DbId, In


class SessionStart(In):
    device_id: DbId | None = Field(None, description="device to run on (default: the session's)")


class SessionStop(In):
    note: Annotated[str, Field(max_length=500)] | None = Field(
        None, description="why the session ended early (completed, not aborted)"
    )


class EstopOut(BaseModel):
    """What the emergency stop did: the device was told at once; the session is aborted."""

    session_id: int
    device_acknowledged: bool = Field(description="the board acknowledged within 1 s")
    error: str | None = Field(description="why no acknowledgement arrived, if so")


class ViewerOut(BaseModel):
    viewer_id: int
    user_id: int | None
    sent: int
    dropped: int = Field(description="telemetry messages dropped because the viewer was slow")
    queued: int


class LiveOut(BaseModel):
    """A session as its runner sees it now (``live`` false when no runner drives it)."""

    session_id: int
    live: bool
    state: SessionState
    phase: str | None
    t_s: float | None = Field(description="session time of the newest sample, s")
    repetitions_completed: int | None
    repetitions_prescribed: int | None
    samples: int | None
    chunks_written: int | None
    write_failures: int | None
    viewers: list[ViewerOut]
