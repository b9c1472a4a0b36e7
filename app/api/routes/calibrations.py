"""Finger-size calibrations of a patient: the service solves and judges each one."""

from __future__ import annotations

import math
from typing import Annotated

from fastapi import APIRouter, Path
from sqlalchemy import select

from app.api.deps import CurrentCaller, Db, ReadablePatient, TreatablePatient, owned
from app.api.pagination import Page, Paging, fetch_page
from app.api.problems import FieldError, field_error, invalid
from app.auth import audit
from app.calibration.evaluate import evaluate_calibration
from app.db.enums import AuditAction, CalibrationStatus
from app.db.models import Device, FingerCalibration, FingerMeasurement
from app.schemas.common import DB_ID_MAX
from app.schemas.patients import CalibrationCreate, CalibrationOut
from device.geometry import FingerGeometry, load_finger

router = APIRouter(prefix="/patients/{patient_id}/calibrations", tags=["calibrations"])
CalibrationId = Annotated[int, Path(ge=1, le=DB_ID_MAX)]


def _geometry(finger: str) -> FingerGeometry | None:
    try:
        return load_finger(finger)
    except FileNotFoundError:
        return None


@router.get("", response_model=Page[CalibrationOut])
def list_calibrations(
    patient: ReadablePatient, caller: CurrentCaller, db: Db, page: Paging
) -> Page[CalibrationOut]:
    """The patient's calibrations (accepted and rejected), newest first."""
    stmt = (
        select(FingerCalibration)
        .where(FingerCalibration.patient_id == patient.id)
        .order_by(FingerCalibration.performed_at.desc(), FingerCalibration.id.desc())
    )
    rows, total = fetch_page(db, stmt, page)
    audit.record(
        db,
        caller,
        AuditAction.READ,
        "finger_calibration",
        None,
        patient.id,
        detail={"ids": [c.id for c in rows]},
    )
    db.commit()
    items = [CalibrationOut.of(c) for c in rows]
    return Page(items=items, total=total, limit=page.limit, offset=page.offset)


@router.post("", response_model=CalibrationOut, status_code=201)
def create_calibration(
    body: CalibrationCreate, patient: TreatablePatient, caller: CurrentCaller, db: Db
) -> CalibrationOut:
    """Solve the proximal length from the readings and store the record, accepted or
    rejected with its reasons (a rejection is a stored result, not an error)."""
    errors: list[FieldError] = []
    geom = _geometry(body.finger)
    if geom is None:
        errors.append(
            field_error(
                ("body", "finger"),
                f"no linkage geometry for the {body.finger} finger yet",
                "geometry.missing",
            )
        )
    measurement = None
    if body.measurement_id is not None:
        measurement = db.get(FingerMeasurement, body.measurement_id)
        if measurement is None or measurement.patient_id != patient.id:
            errors.append(
                field_error(
                    ("body", "measurement_id"), "no such measurement of this patient", "not_found"
                )
            )
        elif measurement.finger != body.finger:
            errors.append(
                field_error(
                    ("body", "measurement_id"),
                    f"measurement is of the {measurement.finger} finger",
                    "finger.mismatch",
                )
            )
    if body.device_id is not None:
        device = db.get(Device, body.device_id)
        if device is None:
            errors.append(field_error(("body", "device_id"), "no such device", "not_found"))
        elif body.finger.value not in device.fingers_fitted:
            errors.append(
                field_error(
                    ("body", "device_id"),
                    f"device has no {body.finger} finger component",
                    "device.finger",
                )
            )
    if errors or geom is None:
        raise invalid(errors)
    c2 = geom.c2_stop if body.c2_stop_mm is None else body.c2_stop_mm
    q_b = [math.radians(v) for v in body.samples.q_B_deg]
    result = evaluate_calibration(
        geom,
        body.samples.stroke_mm,
        q_b,
        body.calibration_stroke_mm,
        c2,
        measurement.proximal_mm if measurement else None,
    )
    cal = FingerCalibration(
        patient_id=patient.id,
        finger=body.finger,
        device_id=body.device_id,
        measurement_id=body.measurement_id,
        calibration_stroke_mm=body.calibration_stroke_mm,
        c2_stop_mm=c2,
        raw_samples={"stroke_mm": list(body.samples.stroke_mm), "q_B_rad": q_b},
        estimated_proximal_mm=result.estimated_proximal_mm,
        fit_rms_mm=result.fit_rms_mm,
        stroke_spread_mm=result.stroke_spread_mm,
        q_b_spread_rad=result.q_b_spread_rad,
        status=CalibrationStatus.ACCEPTED if result.accepted else CalibrationStatus.REJECTED,
        rejection_reason=result.rejection_reason,
        performed_by_id=caller.id,
    )
    cal.measurement = measurement
    db.add(cal)
    db.flush()
    audit.record(
        db,
        caller,
        AuditAction.CREATE,
        "finger_calibration",
        cal.id,
        patient.id,
        detail={"status": cal.status},
    )
    db.commit()
    return CalibrationOut.of(cal)


@router.get("/{calibration_id}", response_model=CalibrationOut)
def get_calibration(
    calibration_id: CalibrationId, patient: ReadablePatient, caller: CurrentCaller, db: Db
) -> CalibrationOut:
    cal = owned(db, FingerCalibration, calibration_id, patient, "calibration")
    audit.record(db, caller, AuditAction.READ, "finger_calibration", cal.id, patient.id)
    db.commit()
    return CalibrationOut.of(cal)
