"""Patient records, their therapist assignments and their patient account."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path, Query, Request
from fastapi.concurrency import run_in_threadpool
from pydantic import TypeAdapter
from sqlalchemy import bindparam, or_, select

from app.api.crud import apply_changes
from app.api.deps import (
    AdminCaller,
    Credentials,
    CurrentCaller,
    Db,
    ReadablePatient,
    Revocations,
    StaffCaller,
    TreatablePatient,
    authenticate,
    flush,
)
from app.api.pagination import Page, Paging, fetch_page_rows
from app.api.problems import field_error, invalid
from app.auth import audit
from app.auth.access import viewer, visible_to
from app.auth.revocation import PatientAccessRemoved
from app.db.enums import AuditAction, Role
from app.db.models import Patient, PatientTherapist, User
from app.schemas.common import DB_ID_MAX
from app.schemas.patients import AccountLink, PatientCreate, PatientOut, PatientUpdate

router = APIRouter(prefix="/patients", tags=["patients"])
UserId = Annotated[int, Path(ge=1, le=DB_ID_MAX)]


_LIST_KEYS = [k for k in PatientOut.model_fields if k != "therapist_ids"]
_LIST_COLUMNS = [getattr(Patient, k) for k in _LIST_KEYS]
_ITEMS = TypeAdapter(list[PatientOut])
_SEARCH = or_(
    Patient.identifier.ilike(bindparam("like")), Patient.diagnosis.ilike(bindparam("like"))
)
# The most read list: its statements are built once per (role, searching), the caller, the
# search and the page bound at execution; columns, not ORM objects (docs/service-design.md).
_LIST = {
    (role, searching): select(*_LIST_COLUMNS)
    .where(visible_to(role), *([_SEARCH] if searching else []))
    .order_by(Patient.identifier)
    for role in Role
    for searching in (False, True)
}
_THERAPISTS = (
    select(PatientTherapist.patient_id, PatientTherapist.therapist_id)
    .where(PatientTherapist.patient_id.in_(bindparam("ids", expanding=True)))
    .order_by(PatientTherapist.therapist_id)
)


@router.get("", response_model=Page[PatientOut])
async def list_patients(
    request: Request,
    credentials: Credentials,
    db: Db,
    page: Paging,
    q: Annotated[
        str | None, Query(max_length=100, description="search identifier, diagnosis")
    ] = None,
) -> Page[PatientOut]:
    """The patients the caller may see, by identifier."""
    # The most read endpoint: all its database work in one worker-thread hop (the token,
    # three indexed queries, the audit insert and its commit; docs/service-design.md
    # "Thread hops").
    def work() -> Page[PatientOut]:
        caller = authenticate(request, db, credentials)
        params = {**viewer(caller.user), "like": f"%{(q or '').lower()}%"}
        rows, total = fetch_page_rows(db, _LIST[(caller.role, bool(q))], page, params)
        therapists = _therapist_ids(db, [r.id for r in rows])
        items = _ITEMS.validate_python(  # the rows end with _total, which zip leaves out
            [dict(zip(_LIST_KEYS, r, strict=False), therapist_ids=therapists[r.id])
             for r in rows]
        )  # fmt: skip
        audit.record_reads(db, caller, "patient", [(r.id, r.id) for r in rows])
        db.commit()  # the read's audit entry, last: the write lock is held only for the commit
        return Page(items=items, total=total, limit=page.limit, offset=page.offset)

    return await run_in_threadpool(work)


def _therapist_ids(db: Db, patient_ids: list[int]) -> dict[int, list[int]]:
    """Assigned therapists per patient in one query (ids ascending), no user rows loaded."""
    out: dict[int, list[int]] = {pid: [] for pid in patient_ids}
    if patient_ids:
        for pid, tid in db.execute(_THERAPISTS, {"ids": patient_ids}):
            out[pid].append(tid)
    return out


@router.post("", response_model=PatientOut, status_code=201)
def create_patient(body: PatientCreate, caller: StaffCaller, db: Db) -> PatientOut:
    """Register a patient; a therapist who registers one is assigned to them."""
    patient = Patient(**body.model_dump(), created_by_id=caller.id)
    db.add(patient)
    flush(db, f"a patient with identifier {body.identifier} exists")
    if caller.role is Role.THERAPIST:
        db.add(PatientTherapist(patient_id=patient.id, therapist_id=caller.id))
    audit.record(db, caller, AuditAction.CREATE, "patient", patient.id, patient.id)
    db.commit()
    db.refresh(patient)
    return PatientOut.of(patient)


@router.get("/{patient_id}", response_model=PatientOut)
def get_patient(patient: ReadablePatient, caller: CurrentCaller, db: Db) -> PatientOut:
    audit.record(db, caller, AuditAction.READ, "patient", patient.id, patient.id)
    db.commit()
    return PatientOut.of(patient)


@router.patch("/{patient_id}", response_model=PatientOut)
def update_patient(
    body: PatientUpdate, patient: TreatablePatient, caller: CurrentCaller, db: Db
) -> PatientOut:
    fields = apply_changes(patient, body)
    flush(db, f"a patient with identifier {body.identifier} exists")
    audit.record(
        db, caller, AuditAction.UPDATE, "patient", patient.id, patient.id, detail={"fields": fields}
    )
    db.commit()
    return PatientOut.of(patient)


def _user_of_role(db: Db, user_id: int, role: Role, field: str) -> User:
    user = db.get(User, user_id)
    if user is None or user.role is not role:
        raise invalid(
            [
                field_error(
                    ("path" if field == "therapist_id" else "body", field),
                    f"user {user_id} is not a {role} account",
                    "user.role",
                )
            ]
        )
    return user


@router.put("/{patient_id}/therapists/{therapist_id}", response_model=PatientOut)
def assign_therapist(
    therapist_id: UserId, caller: AdminCaller, patient: ReadablePatient, db: Db
) -> PatientOut:
    """Assign a therapist to the patient (idempotent; every request is audited)."""
    _user_of_role(db, therapist_id, Role.THERAPIST, "therapist_id")
    changed = db.get(PatientTherapist, (patient.id, therapist_id)) is None
    if changed:
        db.add(PatientTherapist(patient_id=patient.id, therapist_id=therapist_id))
    audit.record(
        db,
        caller,
        AuditAction.CREATE,
        "patient_therapist",
        therapist_id,
        patient.id,
        detail={"changed": changed},
    )
    db.commit()
    db.refresh(patient)
    return PatientOut.of(patient)


@router.delete("/{patient_id}/therapists/{therapist_id}", response_model=PatientOut)
def unassign_therapist(
    therapist_id: UserId,
    caller: AdminCaller,
    patient: ReadablePatient,
    db: Db,
    revocations: Revocations,
) -> PatientOut:
    """Remove a therapist from the patient (idempotent; every request is audited); the
    therapist's open live streams of the patient close."""
    link = db.get(PatientTherapist, (patient.id, therapist_id))
    if link is not None:
        db.delete(link)
    audit.record(
        db,
        caller,
        AuditAction.DELETE,
        "patient_therapist",
        therapist_id,
        patient.id,
        detail={"changed": link is not None},
    )
    db.commit()
    if link is not None:
        revocations.announce(PatientAccessRemoved(therapist_id, patient.id))
    db.refresh(patient)
    return PatientOut.of(patient)


@router.put("/{patient_id}/account", response_model=PatientOut)
def link_account(
    body: AccountLink,
    caller: AdminCaller,
    patient: ReadablePatient,
    db: Db,
    revocations: Revocations,
) -> PatientOut:
    """Link the patient record to a patient-role login (or unlink with null); the login
    linked before loses access (its open live streams of the patient close)."""
    before = patient.account_user_id
    if body.user_id is not None:
        _user_of_role(db, body.user_id, Role.PATIENT, "user_id")
    patient.account_user_id = body.user_id
    flush(db, f"user {body.user_id} is already linked to another patient")
    audit.record(
        db,
        caller,
        AuditAction.UPDATE,
        "patient",
        patient.id,
        patient.id,
        detail={"fields": ["account_user_id"], "user_id": body.user_id},
    )
    db.commit()
    if before is not None and before != body.user_id:
        revocations.announce(PatientAccessRemoved(before, patient.id))
    return PatientOut.of(patient)
