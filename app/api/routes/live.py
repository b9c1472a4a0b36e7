"""Live sessions: start, pause, resume, stop, emergency stop, live view, summary, and the
WebSocket stream of telemetry and events (``docs/service-design.md``).

Access: therapists (assigned) and administrators control sessions; a patient may watch
their own session, start, pause, resume and stop the sessions of their own prescriptions on
the device the therapist scheduled (home use; they change nothing of the prescription), and
e-stop it. Every control is audited with the caller's role. E-stop tells the device first
and only then writes the audit entry.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
from typing import Annotated, Any

from fastapi import APIRouter, Path, Request, WebSocket, WebSocketDisconnect
from fastapi.concurrency import run_in_threadpool
from sqlalchemy import select

from app.api.deps import CurrentCaller, Db, ReadablePatient, owned
from app.api.problems import conflict, forbidden
from app.auth import audit
from app.auth.access import can_see_patient, can_treat
from app.auth.tokens import find_token
from app.db.enums import AuditAction, SessionState
from app.db.models import Patient, Prescription, SessionEvent, TherapySession, User
from app.metrics.outcomes import summarize
from app.schemas.live import EstopOut, LiveOut, SessionStart, SessionStop, ViewerOut
from app.schemas.metrics import SessionSummary
from app.schemas.sessions import SessionOut
from app.sessions.manager import SessionManager
from app.sessions.persistence import event_message
from app.sessions.runner import Request as RunnerRequest
from app.sessions.states import TERMINAL

router = APIRouter(prefix="/patients/{patient_id}/sessions", tags=["live sessions"])
SessionId = Annotated[int, Path(ge=1)]
AUTH_TIMEOUT_S = 10.0
HELLO_EVENTS = 20
WS_POLICY_VIOLATION = 1008


def manager_of(request: Request | WebSocket) -> SessionManager:
    return request.app.state.sessions  # type: ignore[no-any-return]


def _reread(db: Db, s: TherapySession) -> SessionOut:
    db.expire_all()
    fresh = db.get(TherapySession, s.id)
    assert fresh is not None
    return SessionOut.model_validate(fresh)


def _audit(db: Db, caller: CurrentCaller, s: TherapySession, action: str, **detail: Any) -> None:
    audit.record(
        db, caller, AuditAction.UPDATE, "therapy_session", s.id, s.patient_id,
        detail={"action": action, **detail},
    )  # fmt: skip
    db.commit()


def _may_control(
    db: Db, caller: CurrentCaller, s: TherapySession, device_id: int | None
) -> None:
    """A patient controls only sessions of their own prescriptions (the dependency has
    already limited them to their own record), on the device their therapist scheduled:
    they change nothing of the prescription or the session's set-up (403 otherwise)."""
    if can_treat(caller.user):
        return
    rx = db.get(Prescription, s.prescription_id) if s.prescription_id is not None else None
    if rx is None or rx.patient_id != s.patient_id:
        raise forbidden("a patient may control only sessions of their own prescriptions")
    if device_id is not None and device_id != s.device_id:
        raise forbidden("a patient starts the session on the device their therapist chose")


@router.post("/{session_id}/start", response_model=SessionOut)
def start_session(
    session_id: SessionId,
    body: SessionStart,
    patient: ReadablePatient,
    caller: CurrentCaller,
    db: Db,
    request: Request,
) -> SessionOut:
    """Configure the device for the patient and start the protocol (scheduled -> running).
    Staff, or the patient on a session of their own prescription (home use) on its
    scheduled device."""
    s = owned(db, TherapySession, session_id, patient, "session")
    _may_control(db, caller, s, body.device_id)
    manager_of(request).start(db, s, caller.id, body.device_id)
    _audit(db, caller, s, "start", device_id=s.device_id, by=caller.role)
    return _reread(db, s)


_CONTROL_DOCS = {
    "pause": "Hold every finger where it is (running -> paused).",
    "resume": "Continue the protocol from the held pose (paused -> running).",
    "stop": "End the session now as completed (fingers IDLE); the summary is computed.",
}


def _control_route(action: str) -> None:
    """``POST /{session_id}/{action}``: staff, or the patient on a session of their own
    prescription; the optional note is audited with the request."""

    def control(
        session_id: SessionId,
        patient: ReadablePatient,
        caller: CurrentCaller,
        db: Db,
        request: Request,
        body: SessionStop = SessionStop(),  # noqa: B008 (immutable: no note)
    ) -> SessionOut:
        s = owned(db, TherapySession, session_id, patient, "session")
        if action != "pause":  # anyone who sees the session may hold the fingers
            _may_control(db, caller, s, None)
        manager_of(request).request(s.id, RunnerRequest(action, caller.id, body.note))
        _audit(db, caller, s, action, reason=body.note, by=caller.role)
        return _reread(db, s)

    control.__name__ = f"{action}_session"
    who = "Anyone who may see the session." if action == "pause" else (
        "Staff, or the patient (own prescriptions)."
    )
    control.__doc__ = f"{_CONTROL_DOCS[action]} {who}"
    router.post(f"/{{session_id}}/{action}", response_model=SessionOut)(control)


for _action in _CONTROL_DOCS:
    _control_route(_action)


def _who(caller: CurrentCaller) -> str:
    return f"{caller.role} {caller.user.full_name} (user {caller.id})"


@router.post("/{session_id}/estop", response_model=EstopOut)
def estop_session(
    session_id: SessionId, patient: ReadablePatient, caller: CurrentCaller, db: Db,
    request: Request,
) -> EstopOut:  # fmt: skip
    """Emergency stop: the device stops at once (every finger to its safe state, latched);
    the session is aborted with the reason. Any viewer who may see the session may do it."""
    s = owned(db, TherapySession, session_id, patient, "session")
    acked, error = manager_of(request).estop(s.id, caller.id, _who(caller))
    _audit(db, caller, s, "estop", device_acknowledged=acked)
    return EstopOut(session_id=s.id, device_acknowledged=acked, error=error)


@router.get("/{session_id}/live", response_model=LiveOut)
def live_status(
    session_id: SessionId, patient: ReadablePatient, caller: CurrentCaller, db: Db,
    request: Request,
) -> LiveOut:  # fmt: skip
    """The runner's view of the session now and its viewers' back-pressure counters."""
    s = owned(db, TherapySession, session_id, patient, "session")
    audit.record(db, caller, AuditAction.READ, "therapy_session", s.id, patient.id)
    db.commit()
    manager = manager_of(request)
    runner = manager.runner(s.id)
    viewers = [
        ViewerOut(viewer_id=v.viewer_id, user_id=v.user_id, sent=v.sent, dropped=v.dropped,
                  queued=v.queued)
        for v in (manager.broadcaster(s.id).stats() if runner is not None else [])
    ]  # fmt: skip
    if runner is None:
        return LiveOut(
            session_id=s.id, live=False, state=s.state, phase=None, t_s=None,
            repetitions_completed=None, repetitions_prescribed=None, samples=None,
            chunks_written=None, write_failures=None, viewers=viewers,
        )  # fmt: skip
    st = runner.status()
    return LiveOut(
        session_id=s.id, live=True, state=st.state, phase=st.phase, t_s=st.t_s,
        repetitions_completed=st.repetitions_completed,
        repetitions_prescribed=st.repetitions_prescribed, samples=st.samples,
        chunks_written=st.chunks_written, write_failures=st.write_failures, viewers=viewers,
    )  # fmt: skip


@router.get("/{session_id}/summary", response_model=SessionSummary)
async def session_summary(
    session_id: SessionId, patient: ReadablePatient, caller: CurrentCaller, db: Db
) -> SessionSummary:
    """The outcome measures: stored once the session has ended; before that, the measures
    of what has been stored so far."""
    # On the event loop (one of the two most read endpoints: no worker-thread hop; see
    # docs/service-design.md "API latency"): a lookup, the audit insert and its commit.
    # Measures of a session not yet ended are computed from its samples in a worker thread.
    s = owned(db, TherapySession, session_id, patient, "session")
    audit.record_read(db, caller, "session_summary", s.id, patient.id)
    db.commit()
    if s.state in TERMINAL and s.summary:
        return SessionSummary.model_validate(s.summary)
    return SessionSummary.model_validate(await run_in_threadpool(summarize, db, s))


# --- the WebSocket stream -----------------------------------------------------------------------


def _authorise(
    ws: WebSocket, token: str, patient_id: int, session_id: int
) -> tuple[int, dict[str, Any], list[str], bool] | str:
    """(user id, session JSON, recent event messages, terminal) or the refusal text."""
    with ws.app.state.session_factory() as db:
        row = find_token(db, token)
        if row is None:
            return "the token is invalid, expired or revoked"
        user = row.user
        s = db.get(TherapySession, session_id)
        if (
            db.get(Patient, patient_id) is None
            or not can_see_patient(db, user, patient_id)
            or s is None
            or s.patient_id != patient_id
        ):
            return f"session {session_id} not found"
        client = ws.client.host if ws.client else None
        caller = audit.Caller(user=user, client=client, token_id=row.id)
        audit.record(db, caller, AuditAction.READ, "telemetry_stream", s.id, patient_id)
        db.commit()
        events = db.scalars(
            select(SessionEvent)
            .where(SessionEvent.session_id == s.id)
            .order_by(SessionEvent.id.desc())
            .limit(HELLO_EVENTS)
        ).all()
        msgs = [event_message(e, s.state) for e in reversed(events)]
        return (
            user.id,
            SessionOut.model_validate(s).model_dump(mode="json"),
            msgs,
            (s.state in TERMINAL),
        )


def _state_of(ws: WebSocket, session_id: int) -> SessionState | None:
    with ws.app.state.session_factory() as db:
        s = db.get(TherapySession, session_id)
        return None if s is None else s.state


@router.websocket("/{session_id}/stream")
async def stream(ws: WebSocket, patient_id: int, session_id: int) -> None:
    """Live telemetry and events. Send ``{"token": "..."}`` first (browsers cannot set
    headers on WebSockets); then the server sends ``hello`` (the session and its recent
    events) and streams ``telemetry``, ``event`` and ``dropped`` messages until the session
    ends. A viewer may send ``{"type": "estop"}`` (answered with ``estop_result``)."""
    await ws.accept()
    try:
        first = await asyncio.wait_for(ws.receive_json(), AUTH_TIMEOUT_S)
    except (TimeoutError, WebSocketDisconnect, json.JSONDecodeError, KeyError):
        await _close(ws, WS_POLICY_VIOLATION, 'send {"token": ...} first')
        return
    token = first.get("token") if isinstance(first, dict) else None
    if not isinstance(token, str):
        await _close(ws, WS_POLICY_VIOLATION, "the first message must carry the token")
        return
    auth = await run_in_threadpool(_authorise, ws, token, patient_id, session_id)
    if isinstance(auth, str):
        await ws.send_json({"type": "error", "detail": auth})
        await _close(ws, WS_POLICY_VIOLATION, auth)
        return
    user_id, session, recent, terminal = auth
    manager = manager_of(ws)
    broadcaster = manager.broadcaster(session_id) if not terminal else None
    viewer = broadcaster.add_viewer(user_id) if broadcaster is not None else None
    await ws.send_json({"type": "hello", "session": session, "events": recent,
                        "viewer_id": viewer.id if viewer else None})  # fmt: skip
    if broadcaster is None or viewer is None:
        await _close(ws, 1000, "the session has ended")
        return
    if manager.runner(session_id) is None:
        state = await run_in_threadpool(_state_of, ws, session_id)
        if state in TERMINAL:
            broadcaster.remove_viewer(viewer)
            await _close(ws, 1000, "the session has ended")
            return
    sender = asyncio.create_task(broadcaster.serve(viewer, ws.send_text))
    receiver = asyncio.create_task(_receive(ws, manager, session_id, user_id, broadcaster,
                                            viewer))  # fmt: skip
    done, pending = await asyncio.wait({sender, receiver}, return_when=asyncio.FIRST_COMPLETED)
    for task in pending:
        task.cancel()
    broadcaster.remove_viewer(viewer)
    if sender in done and not sender.cancelled() and sender.exception() is None:
        why = sender.result()
        if why == "overflowed":
            await _close(ws, WS_POLICY_VIOLATION, "viewer too slow: events piled up")
        else:
            await _close(ws, 1000, "the session has ended")


async def _receive(
    ws: WebSocket, manager: SessionManager, session_id: int, user_id: int, broadcaster: Any,
    viewer: Any,
) -> None:  # fmt: skip
    """Messages from the viewer: ``estop``; anything else is ignored."""
    while True:
        try:
            msg = await ws.receive_json()
        except (json.JSONDecodeError, KeyError):
            continue
        except (WebSocketDisconnect, RuntimeError):
            return
        if isinstance(msg, dict) and msg.get("type") == "estop":
            broadcaster.expect_answer(viewer)  # the stop ends the session before it returns
            result = await run_in_threadpool(_ws_estop, ws, manager, session_id, user_id)
            broadcaster.answer(viewer, json.dumps({"type": "estop_result", **result}))


def _ws_estop(ws: WebSocket, manager: SessionManager, session_id: int, user_id: int) -> dict:
    try:
        runner = manager.runner(session_id)
        if runner is None:
            raise conflict(f"session {session_id} is not running in this service")
        with ws.app.state.session_factory() as db:
            user = db.get(User, user_id)
            who = f"{user.role} {user.full_name} (user {user_id})" if user else f"user {user_id}"
        acked, error = manager.estop(session_id, user_id, who)
    except Exception as err:  # reported to the viewer, never raised into the socket
        return {"device_acknowledged": False, "error": str(err)}
    with ws.app.state.session_factory() as db:
        user = db.get(User, user_id)
        s = db.get(TherapySession, session_id)
        if user is not None and s is not None:
            caller = audit.Caller(user=user, client=ws.client.host if ws.client else None)
            audit.record(db, caller, AuditAction.UPDATE, "therapy_session", s.id, s.patient_id,
                         detail={"action": "estop", "device_acknowledged": acked,
                                 "via": "stream"})  # fmt: skip
            db.commit()
    return {"device_acknowledged": acked, "error": error}


async def _close(ws: WebSocket, code: int, reason: str) -> None:
    with contextlib.suppress(RuntimeError):  # already closed by the client
        await ws.close(code=code, reason=reason[:120])
