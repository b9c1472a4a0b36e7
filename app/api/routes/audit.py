"""Reading the audit log (administrators only; the log cannot be changed through the API)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query
from sqlalchemy import select
from sqlalchemy.orm import selectinload

from app.api.crud import list_page
from app.api.deps import AdminCaller, Db
from app.api.pagination import Page, Paging
from app.auth.audit import concerning_patient
from app.db.enums import AuditAction
from app.db.models import AuditEvent
from app.schemas.audit import AuditEventOut
from app.schemas.common import DB_ID_MAX

router = APIRouter(prefix="/audit-events", tags=["audit"])


@router.get("", response_model=Page[AuditEventOut])
def list_audit_events(
    caller: AdminCaller,
    db: Db,
    page: Paging,
    patient_id: Annotated[int | None, Query(ge=1, le=DB_ID_MAX)] = None,
    actor_user_id: Annotated[int | None, Query(ge=1, le=DB_ID_MAX)] = None,
    action: Annotated[AuditAction | None, Query()] = None,
) -> Page[AuditEventOut]:
    """Audit entries, newest first, optionally filtered; ``patient_id`` selects every entry
    concerning that patient (its own reads and changes, and the list reads that showed it)."""
    stmt = (
        select(AuditEvent)
        .options(selectinload(AuditEvent.patient_links))
        .order_by(AuditEvent.id.desc())
    )
    if patient_id is not None:
        stmt = stmt.where(concerning_patient(patient_id))
    if actor_user_id is not None:
        stmt = stmt.where(AuditEvent.actor_user_id == actor_user_id)
    if action is not None:
        stmt = stmt.where(AuditEvent.action == action)
    return list_page(db, stmt, page, AuditEventOut)
