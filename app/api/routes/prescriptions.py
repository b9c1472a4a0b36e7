"""Prescriptions of a patient: refused with field-level errors unless they fit the limits."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path, Query
from sqlalchemy import select

from app.api.crud import patient_page, read_owned
from app.api.deps import CurrentCaller, Db, ReadablePatient, TreatablePatient, owned
from app.api.pagination import Page, Paging
from app.api.problems import field_error, invalid
from app.auth import audit
from app.db.enums import AuditAction, PrescriptionStatus
from app.db.models import Prescription, ProtocolTemplate
from app.protocols.checks import check_for_patient
from app.schemas.common import DB_ID_MAX
from app.schemas.protocols import (
    PrescriptionCreate,
    PrescriptionOut,
    PrescriptionUpdate,
    ProtocolCheck,
    ProtocolCheckOut,
    protocol_adapter,
)

router = APIRouter(prefix="/patients/{patient_id}/prescriptions", tags=["prescriptions"])
PrescriptionId = Annotated[int, Path(ge=1, le=DB_ID_MAX)]
# The routes of one prescription match digits only ("{prescription_id:int}"): PATCH or GET
# /prescriptions/validate is then a 405 (only POST is served there), not a 422 on the id.


@router.get("", response_model=Page[PrescriptionOut])
def list_prescriptions(
    patient: ReadablePatient,
    caller: CurrentCaller,
    db: Db,
    page: Paging,
    status: Annotated[PrescriptionStatus | None, Query()] = None,
) -> Page[PrescriptionOut]:
    """The patient's prescriptions, newest first."""
    stmt = (
        select(Prescription)
        .where(Prescription.patient_id == patient.id)
        .order_by(Prescription.created_at.desc(), Prescription.id.desc())
    )
    if status is not None:
        stmt = stmt.where(Prescription.status == status)
    return patient_page(db, caller, patient, stmt, page, PrescriptionOut, "prescription")


@router.post("/validate", response_model=ProtocolCheckOut)
def validate_protocol(
    body: ProtocolCheck, patient: TreatablePatient, caller: CurrentCaller, db: Db
) -> ProtocolCheckOut:
    """Dry run: the errors the protocol would be refused with, without saving anything."""
    errors = check_for_patient(db, patient.id, body.protocol)
    audit.record(
        db,
        caller,
        AuditAction.READ,
        "finger_limits",
        None,
        patient.id,
        detail={"purpose": "protocol check"},
    )
    db.commit()
    return ProtocolCheckOut(valid=not errors, errors=errors)


@router.post("", response_model=PrescriptionOut, status_code=201)
def create_prescription(
    body: PrescriptionCreate, patient: TreatablePatient, caller: CurrentCaller, db: Db
) -> PrescriptionOut:
    """Prescribe a protocol (or a template's) after checking it against the limits."""
    protocol = body.protocol
    if body.template_id is not None:
        tpl = db.get(ProtocolTemplate, body.template_id)
        if tpl is None:
            raise invalid([field_error(("body", "template_id"), "no such template", "not_found")])
        if protocol is None:
            protocol = protocol_adapter.validate_python(tpl.params)
    if protocol is None:
        raise invalid(
            [
                field_error(
                    ("body", "protocol"), "give a protocol or a template_id", "protocol.missing"
                )
            ]
        )
    errors = check_for_patient(db, patient.id, protocol)
    if errors:
        raise invalid(errors, "the protocol does not fit the patient's safe limits")
    rx = Prescription(
        patient_id=patient.id,
        template_id=body.template_id,
        name=body.name,
        kind=protocol.kind,
        params=protocol.model_dump(mode="json"),
        notes=body.notes,
        prescribed_by_id=caller.id,
    )
    db.add(rx)
    db.flush()
    audit.record(
        db, caller, AuditAction.CREATE, "prescription", rx.id, patient.id, detail={"kind": rx.kind}
    )
    db.commit()
    return PrescriptionOut.model_validate(rx)


@router.get("/{prescription_id:int}", response_model=PrescriptionOut)
def get_prescription(
    prescription_id: PrescriptionId, patient: ReadablePatient, caller: CurrentCaller, db: Db
) -> PrescriptionOut:
    rx = read_owned(
        db, caller, patient, Prescription, prescription_id, "prescription", "prescription"
    )
    return PrescriptionOut.model_validate(rx)


@router.patch("/{prescription_id:int}", response_model=PrescriptionOut)
def update_prescription(
    prescription_id: PrescriptionId,
    body: PrescriptionUpdate,
    patient: TreatablePatient,
    caller: CurrentCaller,
    db: Db,
) -> PrescriptionOut:
    """Rename, retire/reactivate or change the protocol (checked again against the limits)."""
    rx = owned(db, Prescription, prescription_id, patient, "prescription")
    if body.protocol is not None:
        errors = check_for_patient(db, patient.id, body.protocol)
        if errors:
            raise invalid(errors, "the protocol does not fit the patient's safe limits")
        rx.kind = body.protocol.kind
        rx.params = body.protocol.model_dump(mode="json")
    if body.name is not None:
        rx.name = body.name
    if body.status is not None:
        rx.status = body.status
    if body.notes is not None:
        rx.notes = body.notes
    audit.record(
        db,
        caller,
        AuditAction.UPDATE,
        "prescription",
        rx.id,
        patient.id,
        detail={"fields": sorted(body.model_dump(exclude_unset=True))},
    )
    db.commit()
    return PrescriptionOut.model_validate(rx)
