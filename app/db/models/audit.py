"""The append-only audit log: who did what, when, to which resource of which patient.

Append-only is enforced by the database itself: the migrations install triggers that refuse
UPDATE and DELETE on ``audit_events`` and ``audit_event_patients`` (SQLite and PostgreSQL).

An entry concerns the patient of its ``patient_id`` and, for a read of a list (one entry per
request, not one per row), the patients of its :class:`AuditEventPatient` links:
``patient_ids`` is all of them, and "who read patient X when" is a query on both.
"""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import JSON, ForeignKey, String
from sqlalchemy.orm import Mapped, mapped_column, relationship

from app.db.base import Base, UTCDateTime, str_enum, utcnow
from app.db.enums import AuditAction, Role


class AuditEvent(Base):
    """One audited action. ``actor_user_id`` is null for anonymous (failed) logins."""

    __tablename__ = "audit_events"

    id: Mapped[int] = mapped_column(primary_key=True)
    occurred_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow, index=True)
    actor_user_id: Mapped[int | None] = mapped_column(
        ForeignKey("users.id", ondelete="RESTRICT"), index=True
    )
    actor_role: Mapped[Role | None] = mapped_column(str_enum(Role, "user_role"))
    action: Mapped[AuditAction] = mapped_column(str_enum(AuditAction, "audit_action"))
    resource_type: Mapped[str] = mapped_column(String(64))
    resource_id: Mapped[str | None] = mapped_column(String(64))
    patient_id: Mapped[int | None] = mapped_column(
        ForeignKey("patients.id", ondelete="RESTRICT"), index=True
    )
    client: Mapped[str | None] = mapped_column(String(100))
    detail: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    patient_links: Mapped[list[AuditEventPatient]] = relationship(
        order_by="AuditEventPatient.patient_id", viewonly=True
    )

    @property
    def patient_ids(self) -> list[int]:
        """Every patient the entry concerns (its ``patient_id`` and its links), ascending."""
        ids = {link.patient_id for link in self.patient_links}
        if self.patient_id is not None:
            ids.add(self.patient_id)
        return sorted(ids)


class AuditEventPatient(Base):
    """One more patient an audit entry concerns (a list read links every patient it showed)."""

    __tablename__ = "audit_event_patients"

    audit_event_id: Mapped[int] = mapped_column(
        ForeignKey("audit_events.id", ondelete="RESTRICT"), primary_key=True
    )
    patient_id: Mapped[int] = mapped_column(
        ForeignKey("patients.id", ondelete="RESTRICT"), primary_key=True, index=True
    )
