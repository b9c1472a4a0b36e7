"""Who may see and change what (the policy the role-isolation tests pin).

* admin: manages users, devices and assignments; sees every patient.
* therapist: sees and treats only the patients assigned to them; reads devices.
* patient: reads only their own patient record and what hangs off it; changes no clinical
  data, but controls (start, pause, resume, stop, e-stop) sessions of their own
  prescriptions on the scheduled device (``app/api/routes/live.py``).
"""

from __future__ import annotations

from sqlalchemy import ColumnElement, select, true
from sqlalchemy.orm import Session

from app.db.enums import Role
from app.db.models import Patient, PatientTherapist, User

STAFF: frozenset[Role] = frozenset({Role.ADMIN, Role.THERAPIST})


def visible_patients(user: User) -> ColumnElement[bool]:
    """SQL condition on :class:`Patient` selecting the patients ``user`` may see."""
    if user.role is Role.ADMIN:
        return true()
    if user.role is Role.THERAPIST:
        assigned = select(PatientTherapist.patient_id).where(
            PatientTherapist.therapist_id == user.id
        )
        return Patient.id.in_(assigned)
    return Patient.account_user_id == user.id


def can_see_patient(db: Session, user: User, patient_id: int) -> bool:
    """Whether ``user`` may read the record of patient ``patient_id``."""
    stmt = select(Patient.id).where(Patient.id == patient_id, visible_patients(user))
    return db.scalar(stmt) is not None


def can_treat(user: User) -> bool:
    """Whether ``user`` may change clinical data of the patients they see."""
    return user.role in STAFF
