"""Writing the append-only audit log.

Entries join the caller's unit of work: a change and its audit entry commit together, and a
read is committed with the request. A read of a list is one entry naming every row it showed
(``detail["ids"]``) and linking every patient among them (:class:`AuditEventPatient`), so
"who read patient X when" stays one indexed query (:func:`concerning_patient`).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from sqlalchemy import ColumnElement, Integer, bindparam, cast, insert, or_, select
from sqlalchemy.orm import Session

from app.db.base import utcnow
from app.db.enums import AuditAction, Role
from app.db.models import AuditEvent, AuditEventPatient, Patient, User

# Core tables: the list-read INSERTs skip the ORM's per-row bookkeeping (the hot path).
EVENTS = AuditEvent.__table__
PATIENT_LINKS = AuditEventPatient.__table__
# Built once: the parameters come with each execution (no per-request statement building).
_INSERT_EVENT = insert(EVENTS).returning(EVENTS.c.id)
# One statement for all the links of an entry (per-row parameter sets cost ~40 us each).
_INSERT_LINKS = insert(PATIENT_LINKS).from_select(
    ["audit_event_id", "patient_id"],
    select(cast(bindparam("event_id"), Integer), Patient.id).where(
        Patient.id.in_(bindparam("ids", expanding=True))
    ),
)


@dataclass(frozen=True)
class Caller:
    """Who is making the request: the authenticated user and the client address."""

    user: User
    client: str | None
    token_id: int | None = None
    principal: Any = None  # app.auth.principals.Principal of the token, when authenticated

    @property
    def id(self) -> int:
        return self.user.id

    @property
    def role(self) -> Role:
        return self.user.role


def record(
    db: Session,
    caller: Caller | None,
    action: AuditAction,
    resource_type: str,
    resource_id: object = None,
    patient_id: int | None = None,
    detail: dict[str, Any] | None = None,
    client: str | None = None,
) -> None:
    """Add one audit entry (committed with the caller's transaction)."""
    db.add(
        AuditEvent(
            occurred_at=utcnow(),
            actor_user_id=caller.id if caller else None,
            actor_role=caller.role if caller else None,
            action=action,
            resource_type=resource_type,
            resource_id=None if resource_id is None else str(resource_id),
            patient_id=patient_id,
            client=caller.client if caller else client,
            detail=detail or {},
        )
    )


def record_read(
    db: Session, caller: Caller, resource_type: str, resource_id: object, patient_id: int | None
) -> None:
    """One READ entry for one resource shown to ``caller``, inserted now (Core, built once:
    the hot read paths; committed with the request like :func:`record`)."""
    db.execute(_INSERT_EVENT, _read_event(caller, resource_type, str(resource_id), patient_id, {}))


def _read_event(
    caller: Caller,
    resource_type: str,
    resource_id: str | None,
    patient_id: int | None,
    detail: dict[str, Any],
) -> dict[str, Any]:
    """The columns of a READ entry by ``caller``, now (for :data:`_INSERT_EVENT`)."""
    return {
        "occurred_at": utcnow(),
        "actor_user_id": caller.id,
        "actor_role": caller.role,
        "action": AuditAction.READ,
        "resource_type": resource_type,
        "resource_id": resource_id,
        "patient_id": patient_id,
        "client": caller.client,
        "detail": detail,
    }


def record_reads(
    db: Session,
    caller: Caller,
    resource_type: str,
    rows: Iterable[tuple[object, int | None]],
) -> None:
    """One READ entry for a list of ``(resource_id, patient_id)`` rows shown to ``caller``.

    The entry's ``detail["ids"]`` names the rows in order; every distinct patient among
    them gets a link row (one INSERT). ``patient_id`` is set when exactly one patient is
    concerned. Nothing is written for an empty list (nothing was read).
    """
    rows = list(rows)
    if not rows:
        return
    patient_ids = sorted({pid for _, pid in rows if pid is not None})
    event = _read_event(
        caller,
        resource_type,
        None,
        patient_ids[0] if len(patient_ids) == 1 else None,
        {"ids": [rid for rid, _ in rows]},
    )
    event_id = db.execute(_INSERT_EVENT, event).scalar_one()
    if len(patient_ids) > 1:
        db.execute(_INSERT_LINKS, {"event_id": event_id, "ids": patient_ids})


def concerning_patient(patient_id: int) -> ColumnElement[bool]:
    """SQL condition on :class:`AuditEvent`: the entry concerns patient ``patient_id``."""
    linked = select(AuditEventPatient.audit_event_id).where(
        AuditEventPatient.patient_id == patient_id
    )
    return or_(AuditEvent.patient_id == patient_id, AuditEvent.id.in_(linked))
