"""Finger-size calibration performed by the device (:mod:`app.calibration.procedure`).

``POST`` begins a run (the finger to the locked stroke, the pin named by
``device.design.fit.stop_for``), ``GET /{run_id}`` shows the live readings and their
stability while the therapist guides the finger onto the pin, ``/capture`` reads the hold
window, judges and stores the calibration, ``/accept`` puts the design fit's limits in force
(or ``capture`` does at once with ``apply_limits``), ``DELETE`` gives up. Staff only.
"""

from __future__ import annotations

import math
from typing import Annotated

from fastapi import APIRouter, Path, Request, Response
from sqlalchemy import select

from app.api.deps import CurrentCaller, Db, TreatablePatient
from app.api.problems import ProblemError, conflict, field_error, invalid, not_found
from app.auth import audit
from app.calibration.evaluate import evaluate_calibration
from app.calibration.procedure import (
    CalibrationRun,
    CalibrationRunError,
    CalibrationRuns,
    DesignFitUnavailableError,
    NoPinError,
    condition_for,
    derived_limits,
)
from app.db.enums import AuditAction, CalibrationStatus, Finger, LimitsSource
from app.db.models import Device, FingerCalibration, FingerMeasurement, PatientFingerLimits
from app.schemas.calibration_runs import (
    CalibrationCapture,
    CalibrationResultOut,
    CalibrationRunCreate,
    CalibrationRunOut,
    LiveReadingsOut,
)
from app.schemas.common import DB_ID_MAX
from app.schemas.patients import CalibrationOut, LimitsOut
from app.sessions.devices import DeviceBusyError, DeviceUnavailableError, DeviceUrlError
from device.contract import FingerLimits
from device.geometry import load_finger

router = APIRouter(prefix="/patients/{patient_id}/calibration-runs", tags=["calibrations"])
RunId = Annotated[int, Path(ge=1, le=DB_ID_MAX)]
INSTRUCTIONS = (
    "The finger is held at the calibration stroke. Insert slider 2's pin at {c2:g} mm, guide "
    "the finger along its free motion until the slider rests on the pin, ask the patient to "
    "hold the pose, then capture."
)


def runs_of(request: Request) -> CalibrationRuns:
    return request.app.state.calibration_runs  # type: ignore[no-any-return]


def _deg(rad: float | None) -> float | None:
    return None if rad is None else math.degrees(rad)


def _readings(run: CalibrationRun) -> LiveReadingsOut:
    r = run.live()
    return LiveReadingsOut(
        samples=r.samples, stroke_mm=r.stroke_mm, q_B_deg=_deg(r.q_B),
        stroke_spread_mm=r.stroke_spread_mm, q_B_spread_deg=_deg(r.q_B_spread),
        stroke_error_mm=r.stroke_error_mm, stable=r.stable,
        unstable_because=list(r.unstable_because),
    )  # fmt: skip


def _out(run: CalibrationRun) -> CalibrationRunOut:
    return CalibrationRunOut(
        run_id=run.id, patient_id=run.patient_id, finger=Finger(run.finger),
        device_id=run.device_id,
        calibration_stroke_mm=run.condition.stroke_mm, c2_stop_mm=run.condition.c2_stop_mm,
        pin=run.condition.pin, pin_proximal_range_mm=run.condition.proximal_range_mm,
        stroke_reached_mm=run.stroke_reached_mm,
        instructions=INSTRUCTIONS.format(c2=run.condition.c2_stop_mm), state=run.state,
        calibration_id=run.calibration_id,
        readings=_readings(run) if run.state == "holding" else None,
    )  # fmt: skip


def _run(request: Request, run_id: int, patient_id: int) -> CalibrationRun:
    run = runs_of(request).get(run_id)
    if run is None or run.patient_id != patient_id:
        raise not_found("calibration run", run_id)
    return run


@router.post("", response_model=CalibrationRunOut, status_code=201)
def begin_run(
    body: CalibrationRunCreate,
    patient: TreatablePatient,
    caller: CurrentCaller,
    db: Db,
    request: Request,
) -> CalibrationRunOut:
    """Bring the finger to the calibration stroke and hold it there for the guidance."""
    errors = []
    try:
        geom = load_finger(body.finger.value)
    except FileNotFoundError:
        geom = None
        errors.append(field_error(("body", "finger"),
                                  f"no linkage geometry for the {body.finger} finger yet",
                                  "geometry.missing"))  # fmt: skip
    meas = db.get(FingerMeasurement, body.measurement_id)
    if meas is None or meas.patient_id != patient.id or meas.finger != body.finger:
        errors.append(field_error(("body", "measurement_id"),
                                  f"no {body.finger} measurement {body.measurement_id} of this "
                                  "patient", "not_found"))  # fmt: skip
    device = db.get(Device, body.device_id)
    if device is None or not device.is_active:
        errors.append(field_error(("body", "device_id"), "no such active device", "not_found"))
    elif body.finger.value not in device.fingers_fitted:
        errors.append(field_error(("body", "device_id"),
                                  f"device has no {body.finger} finger component",
                                  "device.finger"))  # fmt: skip
    if errors or geom is None or meas is None or device is None:
        raise invalid(errors)
    try:
        cond = condition_for(geom, meas.proximal_mm, body.calibration_stroke_mm, body.c2_stop_mm)
    except NoPinError as err:  # name the pin used on the hardware, or re-measure
        loc = ("body", "c2_stop_mm")
        raise invalid([field_error(loc, str(err), "calibration.no_pin")]) from err
    try:
        run = runs_of(request).begin(
            patient.id, body.finger.value, device, cond, meas.middle_mm, meas.proximal_mm, meas.id
        )
    except DeviceUrlError as err:
        raise invalid([field_error(("device", "connection_url"), str(err), "device.url")]) from err
    except DeviceBusyError as err:
        raise conflict(str(err)) from err
    except DeviceUnavailableError as err:
        raise ProblemError(503, "Service Unavailable", str(err), slug="device-unavailable") from err
    except CalibrationRunError as err:
        raise conflict(str(err)) from err
    audit.record(
        db, caller, AuditAction.CREATE, "calibration_run", run.id, patient.id,
        detail={"finger": body.finger, "device_id": device.id,
                "stroke_mm": cond.stroke_mm, "c2_stop_mm": cond.c2_stop_mm},
    )  # fmt: skip
    db.commit()
    return _out(run)


@router.get("/{run_id}", response_model=CalibrationRunOut)
def read_run(
    run_id: RunId, patient: TreatablePatient, caller: CurrentCaller, db: Db, request: Request
) -> CalibrationRunOut:
    """The run now: its state and, while the finger is held, the newest stroke and joint-B
    readings with their stability over the last second (the wizard polls it; every read is
    audited, as the live view's)."""
    run = _run(request, run_id, patient.id)
    audit.record(db, caller, AuditAction.READ, "calibration_run", run.id, patient.id)
    db.commit()
    return _out(run)


@router.post("/{run_id}/capture", response_model=CalibrationResultOut)
def capture(
    run_id: RunId,
    body: CalibrationCapture,
    patient: TreatablePatient,
    caller: CurrentCaller,
    db: Db,
    request: Request,
) -> CalibrationResultOut:
    """Read the sensors over the hold window, solve and judge the proximal length, store
    the calibration and (accepted) derive the finger's safe limits from the design fit."""
    run = _run(request, run_id, patient.id)
    try:
        readings = runs_of(request).capture(run, body.hold_s)
    except CalibrationRunError as err:
        raise conflict(str(err)) from err
    geom = load_finger(run.finger)
    cond = run.condition
    result = evaluate_calibration(
        geom, readings.stroke_mm, readings.q_B, cond.stroke_mm, cond.c2_stop_mm,
        run.manual_proximal_mm, pin_range_mm=cond.proximal_range_mm,
    )  # fmt: skip
    meas = db.get(FingerMeasurement, run.measurement_id) if run.measurement_id else None
    cal = FingerCalibration(
        patient_id=patient.id,
        finger=run.finger,
        device_id=run.device_id,
        measurement_id=run.measurement_id,
        calibration_stroke_mm=cond.stroke_mm,
        c2_stop_mm=cond.c2_stop_mm,
        raw_samples={"stroke_mm": readings.stroke_mm, "q_B_rad": readings.q_B},
        estimated_proximal_mm=result.estimated_proximal_mm,
        fit_rms_mm=result.fit_rms_mm,
        stroke_spread_mm=result.stroke_spread_mm,
        q_b_spread_rad=result.q_b_spread_rad,
        status=CalibrationStatus.ACCEPTED if result.accepted else CalibrationStatus.REJECTED,
        rejection_reason=result.rejection_reason,
        performed_by_id=caller.id,
    )
    cal.measurement = meas
    db.add(cal)
    db.flush()
    audit.record(db, caller, AuditAction.CREATE, "finger_calibration", cal.id, patient.id,
                 detail={"status": cal.status, "device_run": run.id})  # fmt: skip
    limits_out = None
    if result.accepted and result.estimated_proximal_mm is not None:
        row = db.scalars(
            select(PatientFingerLimits).where(
                PatientFingerLimits.patient_id == patient.id,
                PatientFingerLimits.finger == run.finger,
            )
        ).first()
        force = row.force_max_n if row is not None else FingerLimits().force_max_n
        try:
            lim, cal.design_fit = derived_limits(
                run.finger, result.estimated_proximal_mm, run.middle_mm, force
            )
        except DesignFitUnavailableError as err:  # the estimate stands; limits stay as they are
            cal.design_fit = {"available": False, "reason": str(err)}
        else:
            if not usable(lim):
                cal.status = CalibrationStatus.REJECTED
                cal.rejection_reason = (
                    f"the device cannot serve a {run.finger} finger with a proximal phalanx of "
                    f"{result.estimated_proximal_mm:.1f} mm: no reachable range of motion ("
                    + "; ".join(cal.design_fit["reasons"])
                    + ")"
                )
            else:
                run.derived = lim
                if body.apply_limits:
                    limits_out = _apply_limits(db, caller, patient.id, run.finger, row, lim,
                                               cal.id)  # fmt: skip
                    runs_of(request).accepted(run)
    db.commit()
    runs_of(request).captured(run, cal.id, run.derived)
    return CalibrationResultOut(
        calibration=CalibrationOut.of(cal), design_fit=cal.design_fit, limits=limits_out
    )


@router.post("/{run_id}/accept", response_model=LimitsOut)
def accept(
    run_id: RunId, patient: TreatablePatient, caller: CurrentCaller, db: Db, request: Request
) -> LimitsOut:
    """The therapist accepts a captured calibration that passed the checks: the finger's
    safe limits become the ones the design fit derived from its estimate."""
    run = _run(request, run_id, patient.id)
    if run.state != "captured" or run.calibration_id is None:
        raise conflict(f"calibration run {run.id} is {run.state}: capture it first")
    if run.derived is None:
        raise conflict(f"calibration {run.calibration_id} was rejected or has no derived "
                       "limits (see its design fit); retry the calibration")  # fmt: skip
    row = db.scalars(
        select(PatientFingerLimits).where(
            PatientFingerLimits.patient_id == patient.id,
            PatientFingerLimits.finger == run.finger,
        )
    ).first()
    out = _apply_limits(db, caller, patient.id, run.finger, row, run.derived, run.calibration_id)
    db.commit()
    runs_of(request).accepted(run)
    return out


def usable(lim: FingerLimits) -> bool:
    """Whether derived limits leave any range of motion to exercise."""
    return (
        lim.stroke_max_mm > lim.stroke_min_mm
        and lim.q1_max > lim.q1_min
        and lim.q2_max > lim.q2_min
    )


def _apply_limits(
    db: Db,
    caller: CurrentCaller,
    patient_id: int,
    finger: str,
    row: PatientFingerLimits | None,
    lim: FingerLimits,
    calibration_id: int,
) -> LimitsOut:
    action = AuditAction.UPDATE if row else AuditAction.CREATE
    if row is None:
        row = PatientFingerLimits(patient_id=patient_id, finger=finger)
        db.add(row)
    row.stroke_min_mm, row.stroke_max_mm = lim.stroke_min_mm, lim.stroke_max_mm
    row.mcp_min_rad, row.mcp_max_rad = lim.q1_min, lim.q1_max
    row.pip_min_rad, row.pip_max_rad = lim.q2_min, lim.q2_max
    row.force_max_n = lim.force_max_n
    row.source = LimitsSource.CALIBRATION
    row.calibration_id = calibration_id
    row.set_by_id = caller.id
    db.flush()
    deg = math.degrees
    audit.record(
        db, caller, action, "finger_limits", row.id, patient_id,
        detail={"finger": finger, "calibration_id": calibration_id,
                "stroke_min_mm": lim.stroke_min_mm, "stroke_max_mm": lim.stroke_max_mm,
                "mcp_max_deg": deg(lim.q1_max), "pip_max_deg": deg(lim.q2_max),
                "force_max_n": lim.force_max_n, "source": "design fit"},
    )  # fmt: skip
    return LimitsOut.of(row)


@router.delete("/{run_id}", status_code=204, response_class=Response)
def cancel_run(
    run_id: RunId, patient: TreatablePatient, caller: CurrentCaller, db: Db, request: Request
) -> Response:
    """Give up a calibration in progress: the finger IDLE, the device free again."""
    run = _run(request, run_id, patient.id)
    runs_of(request).end(run)
    audit.record(db, caller, AuditAction.DELETE, "calibration_run", run.id, patient.id)
    db.commit()
    return Response(status_code=204)
