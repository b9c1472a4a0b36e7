"""Login, logout, the caller's own account and password."""

from __future__ import annotations

from fastapi import APIRouter, Request, Response
from sqlalchemy import func, select

from app.api.deps import AppSettings, CurrentCaller, Db, Hasher, Revocations, unauthenticated
from app.api.problems import field_error, invalid
from app.auth import audit
from app.auth.passwords import verify_password
from app.auth.revocation import TokensRevoked, UserTokensRevoked
from app.auth.tokens import issue_token
from app.db.base import utcnow
from app.db.enums import AuditAction
from app.db.models import AuthToken, User
from app.schemas.users import LoginRequest, PasswordChange, TokenOut, UserOut

router = APIRouter(prefix="/auth", tags=["auth"])


@router.post("/login", response_model=TokenOut)
def login(
    body: LoginRequest, request: Request, db: Db, hasher: Hasher, settings: AppSettings
) -> TokenOut:
    """Exchange email and password for a bearer token (failed attempts are audited)."""
    user = db.scalars(select(User).where(func.lower(User.email) == body.email.lower())).first()
    client = request.client.host if request.client else None
    # An unknown email costs one hash verification too, so timing does not reveal accounts.
    stored = user.password_hash if user is not None else request.app.state.dummy_hash
    password_ok = verify_password(hasher, stored, body.password)
    if user is None or not user.is_active or not password_ok:
        audit.record(
            db, None, AuditAction.LOGIN_FAILED, "user", detail={"email": body.email}, client=client
        )
        db.commit()
        raise unauthenticated("wrong email or password, or the account is disabled")
    if hasher.check_needs_rehash(user.password_hash):
        user.password_hash = hasher.hash(body.password)
    token, expires_at = issue_token(db, user, settings.token_ttl_s)
    user.last_login_at = utcnow()
    audit.record(db, audit.Caller(user, client), AuditAction.LOGIN, "user", user.id)
    db.commit()
    return TokenOut(access_token=token, expires_at=expires_at, user=UserOut.model_validate(user))


@router.post("/logout", status_code=204, response_class=Response)
def logout(caller: CurrentCaller, db: Db, revocations: Revocations) -> Response:
    """Revoke the token this request carries (its open live streams close)."""
    row = db.get(AuthToken, caller.token_id)
    if row is not None:
        row.revoked_at = utcnow()
    audit.record(db, caller, AuditAction.LOGOUT, "user", caller.id)
    db.commit()
    if row is not None:
        revocations.announce(TokensRevoked(frozenset({row.id})))
    return Response(status_code=204)


@router.get("/me", response_model=UserOut)
def me(caller: CurrentCaller) -> UserOut:
    """The caller's own account."""
    return UserOut.model_validate(caller.user)


@router.post("/password", status_code=204, response_class=Response)
def change_password(
    body: PasswordChange, caller: CurrentCaller, db: Db, hasher: Hasher, revocations: Revocations
) -> Response:
    """Change the caller's password; all the caller's tokens are revoked (log in again) and
    their open live streams close."""
    user = caller.user
    if not verify_password(hasher, user.password_hash, body.current_password):
        raise invalid(
            [field_error(("body", "current_password"), "wrong password", "auth.password")]
        )
    user.password_hash = hasher.hash(body.new_password)
    now = utcnow()
    for tok in user.tokens:
        if tok.revoked_at is None:
            tok.revoked_at = now
    audit.record(db, caller, AuditAction.UPDATE, "user", caller.id, detail={"fields": ["password"]})
    db.commit()
    revocations.announce(UserTokensRevoked(caller.id))
    return Response(status_code=204)
