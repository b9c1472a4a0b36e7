"""Audit-log entries."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from pydantic import Field

from app.db.enums import AuditAction, Role
from app.schemas.common import Out


class AuditEventOut(Out):
    id: int
    occurred_at: datetime
    actor_user_id: int | None
    actor_role: Role | None
    action: AuditAction
    resource_type: str
    resource_id: str | None
    patient_id: int | None = Field(description="the one patient concerned, if exactly one")
    patient_ids: list[int] = Field(description="every patient the entry concerns (list reads)")
    client: str | None
    detail: dict[str, Any]
