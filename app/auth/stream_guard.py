"""Ends open live streams whose access has ended (``docs/service-design.md``, "Access
revocation of live streams").

Each open stream registers its viewer with :meth:`StreamGuard.open` (on the event loop) and
waits on the returned :class:`Watch`'s ``ended`` future besides its sender and receiver;
``ended`` gets the reason when any of these happens:

* an :mod:`app.auth.revocation` event names the viewer's token, user, or user and patient
  (the guard is a listener: it only schedules the end on the stream's loop with
  ``call_soon_threadsafe``, so the announcing thread never waits);
* the token's ``expires_at`` passes (a ``loop.call_at`` timer; no event needed);
* the database, re-read in a worker thread when the stream opens and every ``recheck_s``
  (5 s) after, no longer lets the token see the patient (the backstop for a change nobody
  announced; a :class:`~app.auth.revocation.UserAccessChanged` event re-reads at once).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import threading
from collections.abc import Callable
from datetime import datetime

import anyio.to_thread
from sqlalchemy.exc import SQLAlchemyError
from sqlalchemy.orm import Session

from app.auth.access import can_see_patient
from app.auth.revocation import (
    AccessEvent,
    PatientAccessRemoved,
    RevocationRegistry,
    TokensRevoked,
    UserAccessChanged,
    UserDeactivated,
    UserTokensRevoked,
)
from app.db.base import utcnow
from app.db.models import AuthToken

log = logging.getLogger(__name__)

RECHECK_S = 5.0  # the database backstop's period, s
TOKEN_REVOKED = "the token was revoked"
TOKEN_EXPIRED = "the token has expired"
ACCESS_REMOVED = "access to this patient was removed"
DEACTIVATED = "the account was deactivated"


class Watch:
    """One open stream's viewer: what it was authorised with and the future of its end."""

    def __init__(
        self,
        token_id: int,
        user_id: int,
        patient_id: int,
        expires_at: datetime,
        loop: asyncio.AbstractEventLoop,
    ) -> None:
        self.token_id = token_id
        self.user_id = user_id
        self.patient_id = patient_id
        self.expires_at = expires_at
        self.loop = loop
        self.ended: asyncio.Future[str] = loop.create_future()
        self.recheck = asyncio.Event()  # set on the loop: re-read the database now
        self._timer: asyncio.TimerHandle | None = None
        self._backstop: asyncio.Task[None] | None = None

    def end(self, reason: str) -> None:
        """End the stream with ``reason`` (any thread; never waits)."""
        self._on_loop(self._resolve, reason)

    def recheck_soon(self) -> None:
        """Re-read the database now instead of at the next period (any thread)."""
        self._on_loop(self.recheck.set)

    def _on_loop(self, fn: Callable[..., object], *args: object) -> None:
        with contextlib.suppress(RuntimeError):  # the loop has closed: so has the stream
            self.loop.call_soon_threadsafe(fn, *args)

    def _resolve(self, reason: str) -> None:
        if not self.ended.done():
            self.ended.set_result(reason)


def reason_for(event: AccessEvent, watch: Watch) -> str | None:
    """Why ``event`` ends ``watch``'s stream, or None if it does not."""
    match event:
        case TokensRevoked(token_ids=ids) if watch.token_id in ids:
            return TOKEN_REVOKED
        case UserTokensRevoked(user_id=uid) if uid == watch.user_id:
            return TOKEN_REVOKED
        case UserDeactivated(user_id=uid) if uid == watch.user_id:
            return DEACTIVATED
        case PatientAccessRemoved(user_id=uid, patient_id=pid) if (
            uid == watch.user_id and pid == watch.patient_id
        ):
            return ACCESS_REMOVED
    return None


def refusal(db: Session, token_id: int, patient_id: int) -> str | None:
    """Why token ``token_id`` may no longer see patient ``patient_id`` (the database's
    word), or None if it still may."""
    token = db.get(AuthToken, token_id)
    if token is None:
        return TOKEN_REVOKED
    if not token.user.is_active:
        return DEACTIVATED
    if token.revoked_at is not None:
        return TOKEN_REVOKED
    if token.expires_at <= utcnow():
        return TOKEN_EXPIRED
    if not can_see_patient(db, token.user, patient_id):
        return ACCESS_REMOVED
    return None


class StreamGuard:
    """The open streams of one app and what ends them (``app.state.stream_guard``)."""

    def __init__(
        self,
        registry: RevocationRegistry,
        session_factory: Callable[[], Session],
        recheck_s: float = RECHECK_S,
    ) -> None:
        self.session_factory = session_factory
        self.recheck_s = recheck_s
        self._lock = threading.Lock()
        self._watches: set[Watch] = set()
        registry.add_listener(self.on_event)

    def open(self, token_id: int, user_id: int, patient_id: int, expires_at: datetime) -> Watch:
        """Watch a stream that was just authorised (call on its event loop); end it with
        :meth:`close`. The database is re-read once at once (a change committed between
        the authorisation and this call was announced to nobody watching)."""
        loop = asyncio.get_running_loop()
        watch = Watch(token_id, user_id, patient_id, expires_at, loop)
        left_s = (expires_at - utcnow()).total_seconds()
        watch._timer = loop.call_at(loop.time() + max(0.0, left_s), watch._resolve, TOKEN_EXPIRED)
        with self._lock:
            self._watches.add(watch)
        watch._backstop = loop.create_task(self._backstop(watch))
        return watch

    def close(self, watch: Watch) -> None:
        """The stream has ended: forget it (event loop)."""
        with self._lock:
            self._watches.discard(watch)
        if watch._timer is not None:
            watch._timer.cancel()
        if watch._backstop is not None:
            watch._backstop.cancel()
        if not watch.ended.done():
            watch.ended.cancel()

    def open_count(self) -> int:
        with self._lock:
            return len(self._watches)

    def on_event(self, event: AccessEvent) -> None:
        """Registry listener (the announcing thread): end the streams ``event`` names."""
        with self._lock:
            watches = list(self._watches)
        for watch in watches:
            if isinstance(event, UserAccessChanged):
                if event.user_id == watch.user_id:
                    watch.recheck_soon()
            elif (reason := reason_for(event, watch)) is not None:
                watch.end(reason)

    def check(self, watch: Watch) -> str | None:
        """:func:`refusal` for ``watch`` on a session of its own (worker thread); None when
        the database cannot answer now (the stream goes on; logged)."""
        try:
            with self.session_factory() as db:
                return refusal(db, watch.token_id, watch.patient_id)
        except SQLAlchemyError as err:
            log.warning("stream access re-check of token %s failed: %s", watch.token_id, err)
            return None

    async def _backstop(self, watch: Watch) -> None:
        while not watch.ended.done():
            reason = await anyio.to_thread.run_sync(self.check, watch)
            if reason is not None:
                watch._resolve(reason)
                return
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(watch.recheck.wait(), self.recheck_s)
            watch.recheck.clear()
