"""Therapy sessions and their events."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any

from pydantic import Field

from app.db.enums import EventKind, EventPriority, Finger, SessionState
from app.protocols.params import Protocol
from app.schemas.common import DbId, In, Out, UtcDatetime


class SessionCreate(In):
    prescription_id: DbId
    device_id: DbId | None = Field(None, description="device to run on; may be chosen later")
    scheduled_for: UtcDatetime | None = None


class SessionCancel(In):
    reason: Annotated[str, Field(min_length=1, max_length=500)]


class SessionOut(Out):
    id: int
    patient_id: int
    prescription_id: int | None
    device_id: int | None
    state: SessionState
    abort_reason: str | None
    protocol: Protocol
    telemetry_rate_hz: float
    scheduled_for: datetime | None
    started_at: datetime | None
    ended_at: datetime | None
    summary: dict[str, Any] | None = Field(description="outcome measures once ended")
    created_by_id: int | None
    created_at: datetime


class SessionEventOut(Out):
    id: int
    session_id: int
    t_s: float | None
    occurred_at: datetime
    kind: EventKind
    priority: EventPriority
    finger: Finger | None
    message: str
    data: dict[str, Any]
    actor_user_id: int | None


class TelemetryWindow(Out):
    """Stored telemetry of a time window: ``t_s`` (n,) and one (n, fingers) array per
    channel; angles in degrees at this edge, mode and fault as device codes."""

    session_id: int
    fingers: list[Finger]
    from_s: float
    to_s: float
    t_s: list[float]
    stroke_mm: list[list[float]]
    q_B_deg: list[list[float]]
    force_n: list[list[float]]
    pwm: list[list[float]]
    pwm_limit: list[list[float]]
    mcp_deg: list[list[float]]
    pip_deg: list[list[float]]
    reference: list[list[float]] = Field(description="stroke mm or force N, by mode")
    mode: list[list[int]]
    fault: list[list[int]]
