"""Request dependencies: the database session, the caller, role checks and patient access.

Access checks run as dependencies, before the request body is validated, so a caller who may
not touch a patient learns nothing from validation errors either.

Nothing that touches the database runs on the event loop: the session, the caller and the
patient lookups are plain functions, which FastAPI runs in worker threads, and so are the
handlers. A pool checkout can wait (every connection busy), and a wait on the loop froze
the whole service, e-stops and live views included (``docs/service-design.md``, "Nothing
blocks the event loop"); ``tests/app/test_event_loop_audit.py`` fails if a query, a pool
checkout or a commit runs on the loop's thread. Dependencies that only read what is
already loaded (settings, role checks) stay ``async``: no thread hop for them.
"""

from __future__ import annotations

from collections.abc import AsyncIterator
from typing import Annotated, TypeVar

from argon2 import PasswordHasher
from fastapi import Depends, Path, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from sqlalchemy import bindparam, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from app.api.problems import ProblemError, conflict, forbidden, not_found
from app.auth.access import can_treat, viewer, visible_to
from app.auth.audit import Caller
from app.auth.principals import Principal
from app.auth.revocation import RevocationRegistry
from app.auth.tokens import find_token
from app.config import Settings
from app.db.enums import Role
from app.db.models import Patient
from app.schemas.common import DB_ID_MAX

M = TypeVar("M")

bearer = HTTPBearer(auto_error=False, description="token from POST /api/v1/auth/login")


async def get_db(request: Request) -> AsyncIterator[Session]:
    """One session per request; the handler commits its unit of work.

    Made on the loop: creating a session does no I/O (it connects at its first query, in a
    worker thread). Closed on the loop too when it holds no connection (the handler
    committed or never queried); one still in a transaction is closed in a worker thread,
    since returning its connection rolls it back."""
    session = request.app.state.session_factory()
    try:
        yield session
    finally:
        if session.in_transaction():
            await run_in_threadpool(session.close)
        else:
            session.close()


async def get_settings(request: Request) -> Settings:
    return request.app.state.settings


async def get_hasher(request: Request) -> PasswordHasher:
    return request.app.state.hasher


async def get_revocations(request: Request) -> RevocationRegistry:
    """Where routes announce that access ended (after their commit)."""
    return request.app.state.revocations


Db = Annotated[Session, Depends(get_db)]
AppSettings = Annotated[Settings, Depends(get_settings)]
Hasher = Annotated[PasswordHasher, Depends(get_hasher)]
Revocations = Annotated[RevocationRegistry, Depends(get_revocations)]


def unauthenticated(detail: str) -> ProblemError:
    return ProblemError(
        401, "Unauthorized", detail, slug="unauthenticated", headers={"WWW-Authenticate": "Bearer"}
    )


Credentials = Annotated[HTTPAuthorizationCredentials | None, Depends(bearer)]


def authenticate(request: Request, db: Session, credentials: Credentials) -> Caller:
    """The caller of ``credentials`` (one indexed lookup; call it in a worker thread), or
    401. Every request checks its token in the database, so a revocation, an expiry or a
    deactivation acts on the next request; who the token belongs to is also remembered in
    memory, where only the emergency stops look (:mod:`app.auth.principals`)."""
    if credentials is None:
        raise unauthenticated("a bearer token is required")
    token = find_token(db, credentials.credentials)
    if token is None:
        raise unauthenticated("the token is invalid, expired or revoked")
    user = token.user
    principal = request.app.state.principals.remember(
        credentials.credentials, Principal.of(token)
    )
    client = request.client.host if request.client else None
    return Caller(user=user, client=client, token_id=token.id, principal=principal)


def get_caller(request: Request, db: Db, credentials: Credentials) -> Caller:
    """The authenticated caller (:func:`authenticate`), or 401."""
    return authenticate(request, db, credentials)


CurrentCaller = Annotated[Caller, Depends(get_caller)]


async def require_admin(caller: CurrentCaller) -> Caller:
    if caller.role is not Role.ADMIN:
        raise forbidden("administrators only")
    return caller


async def require_staff(caller: CurrentCaller) -> Caller:
    if not can_treat(caller.user):
        raise forbidden("therapists and administrators only")
    return caller


AdminCaller = Annotated[Caller, Depends(require_admin)]
StaffCaller = Annotated[Caller, Depends(require_staff)]


_READABLE = {  # per role, built once: the check runs on most requests
    role: select(Patient).where(Patient.id == bindparam("patient_id"), visible_to(role))
    for role in Role
}


PatientIdPath = Annotated[int, Path(ge=1, le=DB_ID_MAX)]


def find_readable_patient(db: Session, caller: Caller, patient_id: int) -> Patient:
    """Patient ``patient_id`` if ``caller`` may see it (404 otherwise, existence hidden);
    existence and access in one query. The caller's principal remembers it (an e-stop of
    this patient's sessions then needs no database)."""
    patient = db.scalars(
        _READABLE[caller.role], {"patient_id": patient_id, **viewer(caller.user)}
    ).first()
    if patient is None:
        raise not_found("patient", patient_id)
    if caller.principal is not None:
        caller.principal.patients.add(patient.id)
    return patient


def readable_patient(db: Db, caller: CurrentCaller, patient_id: PatientIdPath) -> Patient:
    """The patient of the path (:func:`find_readable_patient`)."""
    return find_readable_patient(db, caller, patient_id)


async def treatable_patient(
    caller: CurrentCaller, patient: Annotated[Patient, Depends(readable_patient)]
) -> Patient:
    """The patient of the path, if the caller may also change its clinical data (403)."""
    if not can_treat(caller.user):
        raise forbidden("patients cannot change clinical records")
    return patient


ReadablePatient = Annotated[Patient, Depends(readable_patient)]
TreatablePatient = Annotated[Patient, Depends(treatable_patient)]


def flush(db: Session, conflict_detail: str) -> None:
    """Send pending changes (ids get assigned); a uniqueness violation becomes 409."""
    try:
        db.flush()
    except IntegrityError as exc:
        db.rollback()
        raise conflict(conflict_detail) from exc


def owned(db: Session, model: type[M], ident: int, patient: Patient, what: str) -> M:
    """Row ``ident`` of ``model`` if it belongs to ``patient`` (404 otherwise)."""
    row = db.get(model, ident)
    if row is None or getattr(row, "patient_id", None) != patient.id:
        raise not_found(what, ident)
    return row
