"""EMG calibrations of a patient."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path
from sqlalchemy import select

from app.api.deps import CurrentCaller, Db, ReadablePatient, TreatablePatient, owned
from app.api.pagination import Page, Paging, fetch_page
from app.auth import audit
from app.db.enums import AuditAction
from app.db.models import EmgCalibration
from app.schemas.common import DB_ID_MAX
from app.schemas.patients import EmgCalibrationCreate, EmgCalibrationOut

router = APIRouter(prefix="/patients/{patient_id}/emg-calibrations", tags=["emg"])
EmgId = Annotated[int, Path(ge=1, le=DB_ID_MAX)]


@router.get("", response_model=Page[EmgCalibrationOut])
def list_emg_calibrations(
    patient: ReadablePatient, caller: CurrentCaller, db: Db, page: Paging
) -> Page[EmgCalibrationOut]:
    stmt = (
        select(EmgCalibration)
        .where(EmgCalibration.patient_id == patient.id)
        .order_by(EmgCalibration.recorded_at.desc(), EmgCalibration.id.desc())
    )
    rows, total = fetch_page(db, stmt, page)
    audit.record(
        db,
        caller,
        AuditAction.READ,
        "emg_calibration",
        None,
        patient.id,
        detail={"ids": [c.id for c in rows]},
    )
    db.commit()
    items = [EmgCalibrationOut.model_validate(c) for c in rows]
    return Page(items=items, total=total, limit=page.limit, offset=page.offset)


@router.post("", response_model=EmgCalibrationOut, status_code=201)
def create_emg_calibration(
    body: EmgCalibrationCreate, patient: TreatablePatient, caller: CurrentCaller, db: Db
) -> EmgCalibrationOut:
    cal = EmgCalibration(**body.model_dump(), patient_id=patient.id, recorded_by_id=caller.id)
    db.add(cal)
    db.flush()
    audit.record(db, caller, AuditAction.CREATE, "emg_calibration", cal.id, patient.id)
    db.commit()
    return EmgCalibrationOut.model_validate(cal)


@router.get("/{emg_calibration_id}", response_model=EmgCalibrationOut)
def get_emg_calibration(
    emg_calibration_id: EmgId, patient: ReadablePatient, caller: CurrentCaller, db: Db
) -> EmgCalibrationOut:
    cal = owned(db, EmgCalibration, emg_calibration_id, patient, "EMG calibration")
    audit.record(db, caller, AuditAction.READ, "emg_calibration", cal.id, patient.id)
    db.commit()
    return EmgCalibrationOut.model_validate(cal)
