"""Authenticated callers remembered in memory, so an emergency stop needs no database.

An e-stop must reach the device before anything touches the database, and must work while
the database is unavailable (``docs/safety.md``, "Emergency stop path"). Every request that
authenticates through the database (:func:`app.api.deps.get_caller`) leaves here who the
token belongs to (:class:`Principal`); the e-stop routes look the token up here first and
go to the database only for a token not seen yet (through the recording pool, never the
requests').

What the cache may decide is only an emergency stop (the safe direction): every other
request checks its token in the database. It forgets a token when access ends
(:mod:`app.auth.revocation` events: logout, password change, deactivation, a role change)
and at the token's expiry; it remembers at most :data:`CAPACITY` tokens
(least recently used forgotten first). Patients the principal was seen to read are
remembered too: a patient e-stops only the sessions of their own record.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from dataclasses import dataclass, field
from datetime import UTC, datetime

from app.auth.revocation import (
    AccessEvent,
    PatientAccessRemoved,
    TokensRevoked,
    UserAccessChanged,
    UserDeactivated,
    UserTokensRevoked,
)
from app.auth.tokens import digest
from app.db.enums import Role
from app.db.models import AuthToken

CAPACITY = 10_000


@dataclass
class Principal:
    """Who a token belongs to (what an e-stop's authorisation and record need)."""

    token_id: int
    user_id: int
    role: Role
    full_name: str
    expires_at: datetime  # aware, UTC
    patients: set[int] = field(default_factory=set)  # patient records seen readable

    @classmethod
    def of(cls, token: AuthToken) -> Principal:
        """The principal of a live token row (its user loaded with it)."""
        user = token.user
        return cls(token.id, user.id, user.role, user.full_name, token.expires_at)

    @property
    def who(self) -> str:
        return f"{self.role} {self.full_name} (user {self.user_id})"

    @property
    def is_staff(self) -> bool:
        return self.role in (Role.ADMIN, Role.THERAPIST)


def _aware(t: datetime) -> datetime:
    return t if t.tzinfo is not None else t.replace(tzinfo=UTC)


class PrincipalCache:
    """Token digest -> :class:`Principal` (thread-safe; see the module doc)."""

    def __init__(self, capacity: int = CAPACITY) -> None:
        self.capacity = capacity
        self._lock = threading.Lock()
        self._by_key: OrderedDict[str, Principal] = OrderedDict()

    def remember(self, token: str, principal: Principal) -> Principal:
        """Keep ``principal`` for ``token`` (the patients already known are kept)."""
        key = digest(token)
        with self._lock:
            old = self._by_key.pop(key, None)
            if old is not None and old.user_id == principal.user_id:
                principal.patients |= old.patients
            self._by_key[key] = principal
            while len(self._by_key) > self.capacity:
                self._by_key.popitem(last=False)
        return principal

    def lookup(self, token: str) -> Principal | None:
        """The live principal of ``token``, or None (unknown, expired or forgotten)."""
        key = digest(token)
        with self._lock:
            p = self._by_key.get(key)
            if p is None:
                return None
            if _aware(p.expires_at) <= datetime.now(UTC):
                del self._by_key[key]
                return None
            self._by_key.move_to_end(key)
            return p

    def on_access_event(self, event: AccessEvent) -> None:
        """Listener of :class:`app.auth.revocation.RevocationRegistry`."""
        with self._lock:
            items = list(self._by_key.items())
            for key, p in items:
                match event:
                    case TokensRevoked(token_ids=ids) if p.token_id in ids:
                        del self._by_key[key]
                    case UserTokensRevoked(user_id=uid) | UserDeactivated(user_id=uid) if (
                        p.user_id == uid
                    ):
                        del self._by_key[key]
                    case UserAccessChanged(user_id=uid) if p.user_id == uid:
                        del self._by_key[key]
                    case PatientAccessRemoved(user_id=uid, patient_id=pid) if p.user_id == uid:
                        p.patients.discard(pid)
                    case _:
                        pass
