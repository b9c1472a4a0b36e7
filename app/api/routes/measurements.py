"""Manual finger measurements of a patient."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path
from sqlalchemy import select

from app.api.crud import patient_page, read_owned
from app.api.deps import CurrentCaller, Db, ReadablePatient, TreatablePatient
from app.api.pagination import Page, Paging
from app.auth import audit
from app.db.base import utcnow
from app.db.enums import AuditAction
from app.db.models import FingerMeasurement
from app.schemas.common import DB_ID_MAX
from app.schemas.patients import MeasurementCreate, MeasurementOut

router = APIRouter(prefix="/patients/{patient_id}/finger-measurements", tags=["measurements"])
MeasurementId = Annotated[int, Path(ge=1, le=DB_ID_MAX)]


@router.get("", response_model=Page[MeasurementOut])
def list_measurements(
    patient: ReadablePatient, caller: CurrentCaller, db: Db, page: Paging
) -> Page[MeasurementOut]:
    """The patient's measurements, newest first."""
    stmt = (
        select(FingerMeasurement)
        .where(FingerMeasurement.patient_id == patient.id)
        .order_by(FingerMeasurement.measured_at.desc(), FingerMeasurement.id.desc())
    )
    return patient_page(db, caller, patient, stmt, page, MeasurementOut, "finger_measurement")


@router.post("", response_model=MeasurementOut, status_code=201)
def create_measurement(
    body: MeasurementCreate, patient: TreatablePatient, caller: CurrentCaller, db: Db
) -> MeasurementOut:
    data = body.model_dump()
    data["measured_at"] = data["measured_at"] or utcnow()
    m = FingerMeasurement(**data, patient_id=patient.id, measured_by_id=caller.id)
    db.add(m)
    db.flush()
    audit.record(db, caller, AuditAction.CREATE, "finger_measurement", m.id, patient.id)
    db.commit()
    return MeasurementOut.model_validate(m)


@router.get("/{measurement_id}", response_model=MeasurementOut)
def get_measurement(
    measurement_id: MeasurementId, patient: ReadablePatient, caller: CurrentCaller, db: Db
) -> MeasurementOut:
    m = read_owned(
        db, caller, patient, FingerMeasurement, measurement_id, "finger measurement",
        "finger_measurement",
    )  # fmt: skip
    return MeasurementOut.model_validate(m)
