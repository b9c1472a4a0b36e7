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
from datetime import datetime
from typing import Annotated, Any

from fastapi import APIRouter, Path, Request, WebSocket, WebSocketDisconnect
from fastapi.concurrency import run_in_threadpool
from sqlalchemy import select

from app.api.deps import (
    Credentials,
    CurrentCaller,
    Db,
    PatientIdPath,
    ReadablePatient,
    authenticate,
    find_readable_patient,
    owned,
)
from app.api.estop import (
    await_ack,
    principal_for,
    principal_of,
    record_estop,
    require_patient_access,
    sees_patient_in_db,
)
from app.api.problems import conflict, forbidden, not_found
from app.auth import audit
from app.auth.access import can_see_patient, can_treat
from app.auth.principals import Principal
from app.auth.stream_guard import StreamGuard
from app.auth.tokens import find_token
from app.db.enums import AuditAction, SessionState
from app.db.models import Patient, Prescription, SessionEvent, TherapySession
from app.metrics.outcomes import summarize
from app.schemas.common import DB_ID_MAX
from app.schemas.live import EstopOut, LiveOut, SessionStart, SessionStop, ViewerOut
from app.schemas.metrics import SessionSummary
from app.schemas.sessions import SessionOut
from app.sessions.manager import SessionManager
from app.sessions.persistence import event_message
from app.sessions.runner import Request as RunnerRequest
from app.sessions.states import TERMINAL

router = APIRouter(prefix="/patients/{patient_id}/sessions", tags=["live sessions"])
SessionId = Annotated[int, Path(ge=1, le=DB_ID_MAX)]
AUTH_TIMEOUT_S = 10.0
HELLO_EVENTS = 20
WS_POLICY_VIOLATION = 1008
WS_MESSAGE_TOO_BIG = 1009
MAX_WS_MESSAGE_BYTES = 4096  # a viewer sends only {"token": ...} and {"type": "estop"}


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


def _not_live(request: Request, principal: Principal, patient_id: int, session_id: int) -> None:
    """Why session ``session_id`` of ``patient_id`` cannot be e-stopped here (always
    raises): 404 if the caller may not see it or it does not exist, else 409."""
    with request.app.state.record_factory() as db:
        s = db.get(TherapySession, session_id)
        if not sees_patient_in_db(db, principal, patient_id) or (
            s is None or s.patient_id != patient_id
        ):
            raise not_found("session", session_id)
    raise conflict(f"session {session_id} is not running in this service")


@router.post("/{session_id}/estop", response_model=EstopOut)
async def estop_session(
    session_id: SessionId, patient_id: PatientIdPath, request: Request, credentials: Credentials
) -> EstopOut:
    """Emergency stop: the device stops at once (every finger to its safe state, latched);
    the session is aborted with the reason. Any viewer who may see the session may do it.
    The device is told before anything touches the database, and the request never waits
    behind others (docs/safety.md, "Emergency stop path")."""
    principal = await principal_of(request, credentials)
    manager = manager_of(request)
    runner = manager.runner(session_id)
    if runner is None or manager.patient_of(session_id) != patient_id:
        await asyncio.to_thread(_not_live, request, principal, patient_id, session_id)
    await require_patient_access(request, principal, patient_id)
    answer, _committed = runner.estop(principal.user_id, principal.who)  # type: ignore[union-attr]
    acked, error = await await_ack(answer)
    client = request.client.host if request.client else None
    await record_estop(request.app, principal, client, "therapy_session", session_id,
                       patient_id, {"device_acknowledged": acked})  # fmt: skip
    return EstopOut(session_id=session_id, device_acknowledged=acked, error=error)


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
    session_id: SessionId, patient_id: PatientIdPath, request: Request,
    credentials: Credentials, db: Db,
) -> SessionSummary:  # fmt: skip
    """The outcome measures: stored once the session has ended; before that, the measures
    of what has been stored so far."""
    # One of the most read endpoints: all its database work in one worker-thread hop (the
    # access check, the lookup, the audit insert and its commit; the measures of a session
    # not yet ended, from its samples).
    def work() -> SessionSummary:
        caller = authenticate(request, db, credentials)
        patient = find_readable_patient(db, caller, patient_id)
        s = owned(db, TherapySession, session_id, patient, "session")
        audit.record_read(db, caller, "session_summary", s.id, patient.id)
        db.commit()
        if s.state in TERMINAL and s.summary:
            return SessionSummary.model_validate(s.summary)
        return SessionSummary.model_validate(summarize(db, s))

    return await run_in_threadpool(work)


# --- the WebSocket stream -----------------------------------------------------------------------


def _authorise(
    ws: WebSocket, token: str, patient_id: int, session_id: int
) -> tuple[int, int, datetime, dict[str, Any], list[str], bool] | str:
    """(user id, token id, token expiry, session JSON, recent event messages, terminal) or
    the refusal text."""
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
            row.id,
            row.expires_at,
            SessionOut.model_validate(s).model_dump(mode="json"),
            msgs,
            (s.state in TERMINAL),
        )


def _state_of(ws: WebSocket, session_id: int) -> SessionState | None:
    with ws.app.state.session_factory() as db:
        s = db.get(TherapySession, session_id)
        return None if s is None else s.state


@router.websocket("/{session_id}/stream")
async def stream(ws: WebSocket, patient_id: PatientIdPath, session_id: SessionId) -> None:
    """Live telemetry and events. Send ``{"token": "..."}`` first (browsers cannot set
    headers on WebSockets); then the server sends ``hello`` (the session and its recent
    events) and streams ``telemetry``, ``event`` and ``dropped`` messages until the session
    ends. A viewer may send ``{"type": "estop"}`` (answered with ``estop_result``). When the
    viewer's access ends (logout, token revoked or expired, account deactivated, unassigned
    from the patient: ``app/auth/stream_guard.py``) it gets ``access_revoked`` with the
    reason and the stream closes with 1008 within 1 s."""
    await ws.accept()
    try:
        first = await asyncio.wait_for(_receive_message(ws), AUTH_TIMEOUT_S)
    except MessageTooBigError as exc:
        await _close(ws, WS_MESSAGE_TOO_BIG, str(exc))
        return
    except (TimeoutError, WebSocketDisconnect, MalformedMessageError, RuntimeError):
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
    user_id, token_id, expires_at, session, recent, terminal = auth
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
    guard: StreamGuard = ws.app.state.stream_guard
    watch = guard.open(token_id, user_id, patient_id, expires_at)
    sender = asyncio.create_task(broadcaster.serve(viewer, ws.send_text))
    receiver = asyncio.create_task(_receive(ws, manager, session_id, patient_id, token,
                                            broadcaster, viewer))  # fmt: skip
    done, pending = await asyncio.wait({sender, receiver, watch.ended},
                                       return_when=asyncio.FIRST_COMPLETED)  # fmt: skip
    for task in pending:
        task.cancel()
    guard.close(watch)
    broadcaster.remove_viewer(viewer)
    if watch.ended in done:  # access ended: say why, then close
        await asyncio.gather(sender, return_exceptions=True)  # no send of it still in flight
        with contextlib.suppress(RuntimeError, WebSocketDisconnect, OSError):
            await ws.send_json({"type": "access_revoked", "detail": watch.ended.result()})
        await _close(ws, WS_POLICY_VIOLATION, watch.ended.result())
        return
    if sender in done and not sender.cancelled() and sender.exception() is None:
        why = sender.result()
        if why == "overflowed":
            await _close(ws, WS_POLICY_VIOLATION, "viewer too slow: events piled up")
        else:
            await _close(ws, 1000, "the session has ended")


async def _receive(
    ws: WebSocket, manager: SessionManager, session_id: int, patient_id: int, token: str,
    broadcaster: Any, viewer: Any,
) -> None:  # fmt: skip
    """Messages from the viewer: ``estop``; anything else is ignored."""
    while True:
        try:
            msg = await _receive_message(ws)
        except MessageTooBigError as exc:
            await _close(ws, WS_MESSAGE_TOO_BIG, str(exc))
            return
        except MalformedMessageError:  # not JSON, binary, or nested too deep: ignored
            continue
        except (WebSocketDisconnect, RuntimeError):
            return
        if isinstance(msg, dict) and msg.get("type") == "estop":
            broadcaster.expect_answer(viewer)  # the stop ends the session before it returns
            result = await _ws_estop(ws, manager, session_id, patient_id, token)
            broadcaster.answer(viewer, json.dumps({"type": "estop_result", **result}))


async def _ws_estop(
    ws: WebSocket, manager: SessionManager, session_id: int, patient_id: int, token: str
) -> dict[str, Any]:
    """A viewer's e-stop, on the loop: the device first, the audit entry afterwards (the
    viewer was authorised for this session when the stream opened)."""
    try:
        runner = manager.runner(session_id)
        if runner is None:
            raise conflict(f"session {session_id} is not running in this service")
        principal = await principal_for(ws.app, token)
        answer, _committed = runner.estop(principal.user_id, principal.who)
        acked, error = await await_ack(answer)
    except Exception as err:  # reported to the viewer, never raised into the socket
        return {"device_acknowledged": False, "error": str(err)}
    await record_estop(ws.app, principal, ws.client.host if ws.client else None,
                       "therapy_session", session_id, patient_id,
                       {"device_acknowledged": acked, "via": "stream"})  # fmt: skip
    return {"device_acknowledged": acked, "error": error}


async def _close(ws: WebSocket, code: int, reason: str) -> None:
    with contextlib.suppress(RuntimeError):  # already closed by the client
        await ws.close(code=code, reason=reason[:120])


class MalformedMessageError(ValueError):
    """A viewer's message that is not one JSON text frame the stream can read."""


class MessageTooBigError(MalformedMessageError):
    """A viewer's message over :data:`MAX_WS_MESSAGE_BYTES` (closed with 1009)."""


async def _receive_message(ws: WebSocket) -> Any:
    """The viewer's next message, parsed: a text frame of at most
    :data:`MAX_WS_MESSAGE_BYTES` bytes holding JSON. A bigger one raises
    :class:`MessageTooBigError` unread; a binary frame, text that is not JSON or JSON nested
    deeper than the parser's recursion limit raise :class:`MalformedMessageError`; a disconnect
    raises ``WebSocketDisconnect``."""
    message = await ws.receive()
    if message["type"] == "websocket.disconnect":
        raise WebSocketDisconnect(message.get("code", 1000), message.get("reason"))
    text = message.get("text")
    size = len(text) if text is not None else len(message.get("bytes") or b"")
    if size > MAX_WS_MESSAGE_BYTES or (
        text is not None and len(text.encode("utf-8", "surrogatepass")) > MAX_WS_MESSAGE_BYTES
    ):
        raise MessageTooBigError(f"messages are limited to {MAX_WS_MESSAGE_BYTES} bytes")
    if text is None:
        raise MalformedMessageError("binary frames are not read")
    try:
        return json.loads(text)
    except (ValueError, RecursionError) as exc:
        raise MalformedMessageError(f"not JSON: {exc}") from None
