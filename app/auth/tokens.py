"""Opaque bearer tokens: 256 random bits handed out once, stored only as a SHA-256 digest.

A token dies when it expires, when it is revoked (logout) or when its user is deactivated.
"""

from __future__ import annotations

import hashlib
import secrets
from datetime import datetime, timedelta

from sqlalchemy import bindparam, select
from sqlalchemy.orm import Session, contains_eager

from app.db.base import utcnow
from app.db.models import AuthToken, User


def digest(token: str) -> str:
    """SHA-256 hex digest of a token (what the database holds)."""
    return hashlib.sha256(token.encode()).hexdigest()


def issue_token(db: Session, user: User, ttl_s: float) -> tuple[str, datetime]:
    """Create a token for ``user`` valid for ``ttl_s`` seconds; returns it and its expiry."""
    token = secrets.token_urlsafe(32)
    expires_at = utcnow() + timedelta(seconds=ttl_s)
    db.add(AuthToken(user_id=user.id, token_sha256=digest(token), expires_at=expires_at))
    return token, expires_at


# Built once (every authenticated request runs it).
_BY_DIGEST = (
    select(AuthToken)
    .join(AuthToken.user)
    .options(contains_eager(AuthToken.user))
    .where(AuthToken.token_sha256 == bindparam("digest"))
)


def find_token(db: Session, token: str) -> AuthToken | None:
    """The live token record for ``token`` (not expired, not revoked, user active), or None.

    One indexed lookup by digest that loads the user with it (no password hashing here:
    argon2 runs only at login)."""
    row = db.scalars(_BY_DIGEST, {"digest": digest(token)}).first()
    if row is None or row.revoked_at is not None or row.expires_at <= utcnow():
        return None
    if not row.user.is_active:
        return None
    return row
