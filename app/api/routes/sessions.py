"""Therapy sessions of a patient: scheduling, reading, events, telemetry, cancelling.

Starting, pausing, stopping and the emergency stop act on a device: :mod:`.live`
(docs/service-design.md). Cancelling a live session aborts it through its runner.
"""

from __future__ import annotations

from typing import Annotated

import numpy as np
from fastapi import APIRouter, Path, Query, Request
from sqlalchemy import select

from app.api.crud import page_of, patient_page, read_owned
from app.api.deps import CurrentCaller, Db, ReadablePatient, TreatablePatient, owned
from app.api.pagination import Page, Paging, fetch_page
from app.api.problems import FieldError, conflict, field_error, invalid
from app.auth import audit
from app.db.base import utcnow
from app.db.enums import (
    AuditAction,
    EventKind,
    EventPriority,
    Finger,
    PrescriptionStatus,
    SessionState,
)
from app.db.models import Device, Prescription, SessionEvent, TherapySession
from app.protocols.checks import check_for_patient
from app.protocols.params import protocol_fingers
from app.schemas.common import DB_ID_MAX
from app.schemas.protocols import protocol_adapter
from app.schemas.sessions import (
    SessionCancel,
    SessionCreate,
    SessionEventOut,
    SessionOut,
    TelemetryWindow,
)
from app.sessions.persistence import event_message
from app.sessions.reading import read_window
from app.sessions.runner import Request as RunnerRequest
from app.sessions.states import LIVE

router = APIRouter(prefix="/patients/{patient_id}/sessions", tags=["sessions"])
SessionId = Annotated[int, Path(ge=1, le=DB_ID_MAX)]
HOST_RATE_HZ = 20.0  # host link every 0.05 s (sec:board, fig:sample)


@router.get("", response_model=Page[SessionOut])
def list_sessions(
    patient: ReadablePatient,
    caller: CurrentCaller,
    db: Db,
    page: Paging,
    state: Annotated[SessionState | None, Query()] = None,
) -> Page[SessionOut]:
    """The patient's sessions, newest first."""
    stmt = (
        select(TherapySession)
        .where(TherapySession.patient_id == patient.id)
        .order_by(TherapySession.created_at.desc(), TherapySession.id.desc())
    )
    if state is not None:
        stmt = stmt.where(TherapySession.state == state)
    return patient_page(db, caller, patient, stmt, page, SessionOut, "therapy_session")


@router.post("", response_model=SessionOut, status_code=201)
def schedule_session(
    body: SessionCreate, patient: TreatablePatient, caller: CurrentCaller, db: Db
) -> SessionOut:
    """Schedule a run of an active prescription, re-checked against today's limits and,
    when a device is given, against the finger components it has fitted."""
    rx = db.get(Prescription, body.prescription_id)
    if rx is None or rx.patient_id != patient.id:
        raise invalid(
            [
                field_error(
                    ("body", "prescription_id"), "no such prescription of this patient", "not_found"
                )
            ]
        )
    if rx.status is not PrescriptionStatus.ACTIVE:
        raise invalid(
            [
                field_error(
                    ("body", "prescription_id"),
                    "the prescription is retired",
                    "prescription.retired",
                )
            ]
        )
    protocol = protocol_adapter.validate_python(rx.params)
    errors: list[FieldError] = check_for_patient(
        db, patient.id, protocol, prefix=("prescription", "protocol")
    )
    if body.device_id is not None:
        device = db.get(Device, body.device_id)
        if device is None or not device.is_active:
            errors.append(field_error(("body", "device_id"), "no such active device", "not_found"))
        else:
            missing = [
                f.value for f in protocol_fingers(protocol) if f.value not in device.fingers_fitted
            ]
            if missing:
                errors.append(
                    field_error(
                        ("body", "device_id"),
                        f"device lacks finger components: {', '.join(missing)}",
                        "device.finger",
                    )
                )
    if errors:
        raise invalid(errors, "the session cannot be scheduled")
    session = TherapySession(
        patient_id=patient.id,
        prescription_id=rx.id,
        device_id=body.device_id,
        protocol=rx.params,
        telemetry_rate_hz=HOST_RATE_HZ,
        scheduled_for=body.scheduled_for,
        created_by_id=caller.id,
    )
    db.add(session)
    db.flush()
    audit.record(db, caller, AuditAction.CREATE, "therapy_session", session.id, patient.id)
    db.commit()
    return SessionOut.model_validate(session)


@router.get("/{session_id}", response_model=SessionOut)
def get_session(
    session_id: SessionId, patient: ReadablePatient, caller: CurrentCaller, db: Db
) -> SessionOut:
    """One session with its state and, once ended, its summary."""
    s = read_owned(db, caller, patient, TherapySession, session_id, "session", "therapy_session")
    return SessionOut.model_validate(s)


@router.get("/{session_id}/events", response_model=Page[SessionEventOut])
def list_events(
    session_id: SessionId, patient: ReadablePatient, caller: CurrentCaller, db: Db, page: Paging
) -> Page[SessionEventOut]:
    """The session's events in the order they happened."""
    s = owned(db, TherapySession, session_id, patient, "session")
    stmt = select(SessionEvent).where(SessionEvent.session_id == s.id).order_by(SessionEvent.id)
    rows, total = fetch_page(db, stmt, page)
    audit.record(
        db, caller, AuditAction.READ, "session_event", None, patient.id, detail={"session_id": s.id}
    )
    db.commit()
    return page_of(SessionEventOut, rows, total, page)


MAX_WINDOW_S = 120.0
_CHANNEL_FIELDS = (
    "stroke_mm",
    "q_B_deg",
    "force_n",
    "pwm",
    "pwm_limit",
    "mcp_deg",
    "pip_deg",
    "reference",
    "mode",
    "fault",
)


@router.get("/{session_id}/telemetry", response_model=TelemetryWindow)
def read_telemetry(
    session_id: SessionId,
    patient: ReadablePatient,
    caller: CurrentCaller,
    db: Db,
    from_s: Annotated[
        float, Query(ge=0.0, allow_inf_nan=False, description="window start, session time s")
    ] = 0.0,
    to_s: Annotated[
        float | None, Query(gt=0.0, allow_inf_nan=False, description="window end, s")
    ] = None,
) -> TelemetryWindow:
    """Stored telemetry of at most 120 s of the session (page through longer sessions)."""
    s = owned(db, TherapySession, session_id, patient, "session")
    end = from_s + MAX_WINDOW_S if to_s is None else to_s
    if not from_s < end <= from_s + MAX_WINDOW_S:
        raise invalid(
            [
                field_error(
                    ("query", "to_s"),
                    f"to_s must be in (from_s, from_s + {MAX_WINDOW_S:g}] s",
                    "window",
                )
            ]
        )
    block = read_window(db, s.id, from_s, end)
    audit.record(
        db,
        caller,
        AuditAction.READ,
        "telemetry",
        s.id,
        patient.id,
        detail={"from_s": from_s, "to_s": end},
    )
    db.commit()
    if block is None:
        return TelemetryWindow(
            session_id=s.id,
            fingers=[],
            from_s=from_s,
            to_s=end,
            t_s=[],
            **{name: [] for name in _CHANNEL_FIELDS},
        )
    v = block.values
    deg = np.degrees
    return TelemetryWindow(
        session_id=s.id,
        fingers=[Finger(f) for f in block.fingers],
        from_s=from_s,
        to_s=end,
        t_s=block.t_s.tolist(),
        stroke_mm=v["stroke_mm"].tolist(),
        q_B_deg=deg(v["q_B_rad"]).tolist(),
        force_n=v["force_n"].tolist(),
        pwm=v["pwm"].tolist(),
        pwm_limit=v["pwm_limit"].tolist(),
        mcp_deg=deg(v["mcp_rad"]).tolist(),
        pip_deg=deg(v["pip_rad"]).tolist(),
        reference=v["reference"].tolist(),
        mode=v["mode"].tolist(),
        fault=v["fault"].tolist(),
    )


@router.post("/{session_id}/cancel", response_model=SessionOut)
def cancel_session(
    session_id: SessionId,
    body: SessionCancel,
    patient: TreatablePatient,
    caller: CurrentCaller,
    db: Db,
    request: Request,
) -> SessionOut:
    """Abort a session with the reason: a scheduled one at once, a live one through its
    runner (fingers IDLE, outcome measures of what it did); 409 once it has ended."""
    s = owned(db, TherapySession, session_id, patient, "session")
    if s.state in LIVE:
        request.app.state.sessions.request(s.id, RunnerRequest("abort", caller.id, body.reason))
        audit.record(
            db, caller, AuditAction.UPDATE, "therapy_session", s.id, patient.id,
            detail={"state": SessionState.ABORTED, "reason": body.reason},
        )  # fmt: skip
        db.commit()
        db.expire_all()
        return SessionOut.model_validate(db.get(TherapySession, s.id))
    if s.state is not SessionState.SCHEDULED:
        raise conflict(f"session {s.id} is {s.state}; only scheduled sessions can be cancelled")
    s.state = SessionState.ABORTED
    s.abort_reason = body.reason
    s.ended_at = utcnow()
    event = SessionEvent(
        session_id=s.id,
        kind=EventKind.STATE,
        priority=EventPriority.INFO,
        message=f"cancelled before start: {body.reason}",
        data={"from": SessionState.SCHEDULED, "to": SessionState.ABORTED},
        actor_user_id=caller.id,
    )
    db.add(event)
    audit.record(
        db,
        caller,
        AuditAction.UPDATE,
        "therapy_session",
        s.id,
        patient.id,
        detail={"state": s.state, "reason": body.reason},
    )
    db.commit()
    request.app.state.sessions.end_stream(s.id, event_message(event, s.state))
    return SessionOut.model_validate(s)
