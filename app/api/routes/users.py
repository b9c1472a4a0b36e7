"""User accounts (administrators only)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path, Query
from sqlalchemy import select

from app.api.crud import get_or_404, page_of
from app.api.deps import AdminCaller, Db, Hasher, Revocations, flush
from app.api.pagination import Page, Paging, fetch_page
from app.auth import audit
from app.auth.revocation import (
    AccessEvent,
    UserAccessChanged,
    UserDeactivated,
    UserTokensRevoked,
)
from app.db.base import utcnow
from app.db.enums import AuditAction, Role
from app.db.models import User
from app.schemas.common import DB_ID_MAX
from app.schemas.users import UserCreate, UserOut, UserUpdate

router = APIRouter(prefix="/users", tags=["users"])
UserId = Annotated[int, Path(ge=1, le=DB_ID_MAX)]


@router.get("", response_model=Page[UserOut])
def list_users(
    caller: AdminCaller, db: Db, page: Paging, role: Annotated[Role | None, Query()] = None
) -> Page[UserOut]:
    """All accounts, optionally of one role, by id (each account read is audited)."""
    stmt = select(User).order_by(User.id)
    if role is not None:
        stmt = stmt.where(User.role == role)
    rows, total = fetch_page(db, stmt, page)
    audit.record_reads(db, caller, "user", [(u.id, None) for u in rows])
    db.commit()
    return page_of(UserOut, rows, total, page)


@router.post("", response_model=UserOut, status_code=201)
def create_user(body: UserCreate, caller: AdminCaller, db: Db, hasher: Hasher) -> UserOut:
    """Create an account (email unique, case-insensitively)."""
    user = User(
        email=body.email,
        full_name=body.full_name,
        role=body.role,
        password_hash=hasher.hash(body.password),
    )
    db.add(user)
    flush(db, f"an account with email {body.email} exists")
    audit.record(db, caller, AuditAction.CREATE, "user", user.id, detail={"role": user.role})
    db.commit()
    return UserOut.model_validate(user)


@router.get("/{user_id}", response_model=UserOut)
def get_user(user_id: UserId, caller: AdminCaller, db: Db) -> UserOut:
    """One account (reads of accounts are audited: they hold personal data)."""
    user = get_or_404(db, User, user_id, "user")
    audit.record(db, caller, AuditAction.READ, "user", user.id)
    db.commit()
    return UserOut.model_validate(user)


@router.patch("/{user_id}", response_model=UserOut)
def update_user(
    user_id: UserId,
    body: UserUpdate,
    caller: AdminCaller,
    db: Db,
    hasher: Hasher,
    revocations: Revocations,
) -> UserOut:
    """Rename, change role, (de)activate or reset the password; deactivation and a password
    reset revoke the user's tokens (their open live streams close)."""
    user = get_or_404(db, User, user_id, "user")
    was = (user.role, user.is_active)
    changes = body.model_dump(exclude_unset=True)
    for field in ("full_name", "role", "is_active"):
        if field in changes and changes[field] is not None:
            setattr(user, field, changes[field])
    if body.password is not None:
        user.password_hash = hasher.hash(body.password)
    if body.password is not None or body.is_active is False:
        now = utcnow()
        for tok in user.tokens:
            if tok.revoked_at is None:
                tok.revoked_at = now
    audit.record(
        db, caller, AuditAction.UPDATE, "user", user.id, detail={"fields": sorted(changes)}
    )
    db.commit()
    revocations.announce(*_access_events(user, was, body.password is not None))
    return UserOut.model_validate(user)


def _access_events(user: User, was: tuple[Role, bool], password_reset: bool) -> list[AccessEvent]:
    """What an update took away: ``was`` is the (role, active) before it."""
    if was[1] and not user.is_active:
        return [UserDeactivated(user.id)]
    events: list[AccessEvent] = [UserTokensRevoked(user.id)] if password_reset else []
    if user.role is not was[0]:
        events.append(UserAccessChanged(user.id))
    return events
