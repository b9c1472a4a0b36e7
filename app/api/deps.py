"""Request dependencies: the database session, the caller, role checks and patient access.

Access checks run as dependencies, before the request body is validated, so a caller who may
not touch a patient learns nothing from validation errors either.

The dependencies are ``async``: they run on the event loop, not each in a worker thread (a
thread hop per dependency cost more CPU than the work itself: ``docs/service-design.md``
"API latency"). What they do there is short and read-only: open the ORM session (no I/O
until its first query), one indexed token lookup, one access-checked patient lookup.
Handlers stay synchronous (one worker thread each), except the two most read ones (the
patient list and a session's summary), which are ``async`` too.
"""

from __future__ import annotations

from collections.abc import AsyncIterator
from typing import Annotated, TypeVar

from argon2 import PasswordHasher
from fastapi import Depends, Path, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from sqlalchemy import bindparam, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from app.api.problems import ProblemError, conflict, forbidden, not_found
from app.auth.access import can_treat, viewer, visible_to
from app.auth.audit import Caller
from app.auth.tokens import find_token
from app.config import Settings
from app.db.enums import Role
from app.db.models import Patient

M = TypeVar("M")

bearer = HTTPBearer(auto_error=False, description="token from POST /api/v1/auth/login")


async def get_db(request: Request) -> AsyncIterator[Session]:
    """One session per request; the handler commits its unit of work."""
    with request.app.state.session_factory() as session:
        yield session


async def get_settings(request: Request) -> Settings:
    return request.app.state.settings


async def get_hasher(request: Request) -> PasswordHasher:
    return request.app.state.hasher


Db = Annotated[Session, Depends(get_db)]
AppSettings = Annotated[Settings, Depends(get_settings)]
Hasher = Annotated[PasswordHasher, Depends(get_hasher)]


def unauthenticated(detail: str) -> ProblemError:
    return ProblemError(
        401, "Unauthorized", detail, slug="unauthenticated", headers={"WWW-Authenticate": "Bearer"}
    )


async def get_caller(
    request: Request,
    db: Db,
    credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(bearer)],
) -> Caller:
    """The authenticated caller, or 401."""
    if credentials is None:
        raise unauthenticated("a bearer token is required")
    token = find_token(db, credentials.credentials)
    if token is None:
        raise unauthenticated("the token is invalid, expired or revoked")
    client = request.client.host if request.client else None
    return Caller(user=token.user, client=client, token_id=token.id)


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


async def readable_patient(
    db: Db, caller: CurrentCaller, patient_id: Annotated[int, Path(ge=1)]
) -> Patient:
    """The patient of the path, if the caller may see it (404 otherwise, existence hidden);
    existence and access in one query."""
    patient = db.scalars(
        _READABLE[caller.role], {"patient_id": patient_id, **viewer(caller.user)}
    ).first()
    if patient is None:
        raise not_found("patient", patient_id)
    return patient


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
