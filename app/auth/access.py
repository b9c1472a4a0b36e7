"""Who may see and change what (the policy the role-isolation tests pin).

* admin: manages users, devices and assignments; sees every patient.
* therapist: sees and treats only the patients assigned to them; reads devices.
* patient: reads only their own patient record and what hangs off it; changes no clinical
  data, but controls (start, pause, resume, stop, e-stop) sessions of their own
  prescriptions on the scheduled device (``app/api/routes/live.py``).
"""

from __future__ import annotations

from sqlalchemy import ColumnElement, bindparam, select, true
from sqlalchemy.orm import Session

from app.db.enums import Role
from app.db.models import Patient, PatientTherapist, User

STAFF: frozenset[Role] = frozenset({Role.ADMIN, Role.THERAPIST})


def visible_patients(user: User) -> ColumnElement[bool]:
    """SQL condition on :class:`Patient` selecting the patients ``user`` may see."""
    if user.role is Role.ADMIN:
        return true()
    return visible_to(user.role).params(viewer_id=user.id)


# One condition per role, built once; its viewer is the bind parameter ``viewer_id``. Hot
# paths build their statements on it once too and pass ``viewer_id`` when executing (a
# statement built per request cost more than the query it runs: docs/service-design.md).
_VISIBLE: dict[Role, ColumnElement[bool]] = {
    Role.ADMIN: true(),
    Role.THERAPIST: Patient.id.in_(
        select(PatientTherapist.patient_id).where(
            PatientTherapist.therapist_id == bindparam("viewer_id")
        )
    ),
    Role.PATIENT: Patient.account_user_id == bindparam("viewer_id"),
}


def visible_to(role: Role) -> ColumnElement[bool]:
    """:func:`visible_patients` for any user of ``role``, the user's id left as the bind
    parameter ``viewer_id`` (see :func:`viewer`)."""
    return _VISIBLE[role]


def viewer(user: User) -> dict[str, int]:
    """The parameters of :func:`visible_to`'s condition for ``user``."""
    return {"viewer_id": user.id}


def can_see_patient(db: Session, user: User, patient_id: int) -> bool:
    """Whether ``user`` may read the record of patient ``patient_id``."""
    stmt = select(Patient.id).where(Patient.id == patient_id, visible_patients(user))
    return db.scalar(stmt) is not None


def can_treat(user: User) -> bool:
    """Whether ``user`` may change clinical data of the patients they see."""
    return user.role in STAFF
