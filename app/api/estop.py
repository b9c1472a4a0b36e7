"""The emergency stop's path through the API: the device first, the database afterwards.

Every e-stop route (a session's REST e-stop, a viewer's e-stop on the live stream, a
device's e-stop) runs on the event loop and never waits for a turn (admission control
exempts it) or for a request's database connection:

1. **Who**: the bearer token is looked up in the in-memory :class:`PrincipalCache` (filled
   by every authenticated request). Only a token not seen yet goes to the database, in a
   worker thread on the recording pool (``app.state.record_factory``), never the
   requests' pool.
2. **May they**: admins may stop anything; a therapist or a patient may stop what belongs
   to a patient record they were seen to read (the same rule as reading it: 404 otherwise),
   else the database decides, as in (1).
3. **Stop**: the device is told (``Device.estop`` only encodes and queues a frame) and its
   acknowledgement awaited without blocking the loop.
4. **Record**: the audit entry is written afterwards in a worker thread on the recording
   pool, retried while the database is unavailable (:data:`RECORD_RETRY_S`); the answer
   waits for it at most :data:`RECORD_WAIT_S`.

``docs/safety.md``, "Emergency stop path".
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from collections.abc import Callable
from concurrent.futures import Future
from typing import Any

from fastapi import FastAPI, Request
from fastapi.security import HTTPAuthorizationCredentials
from sqlalchemy.exc import SQLAlchemyError
from sqlalchemy.orm import Session

from app.api.deps import unauthenticated
from app.api.problems import not_found
from app.auth import audit
from app.auth.access import can_see_patient
from app.auth.principals import Principal
from app.auth.tokens import find_token
from app.db.enums import AuditAction, Role
from app.db.errors import is_transient
from app.db.models import User
from device.interface import DeviceError

log = logging.getLogger(__name__)

ACK_WAIT_S = 1.0  # the device's acknowledgement
RECORD_WAIT_S = 1.0  # the answer waits this long for the audit entry's first attempt
RECORD_RETRY_S = 60.0  # how long an audit entry is retried while the database is unavailable
RECORD_RETRY_PAUSE_S = 0.5

_background: set[asyncio.Task[Any]] = set()  # records still being written after the answer


def _principal_from_db(app: FastAPI, token: str) -> Principal | None:
    with app.state.record_factory() as db:
        row = find_token(db, token)
        return None if row is None else Principal.of(row)


async def principal_for(app: FastAPI, token: str) -> Principal:
    """Who ``token`` belongs to (cache first, else the database in a worker thread), or 401."""
    cache = app.state.principals
    principal = cache.lookup(token)
    if principal is None:
        principal = await asyncio.to_thread(_principal_from_db, app, token)
        if principal is None:
            raise unauthenticated("the token is invalid, expired or revoked")
        principal = cache.remember(token, principal)
    return principal


async def principal_of(
    request: Request, credentials: HTTPAuthorizationCredentials | None
) -> Principal:
    """The caller of an e-stop request (:func:`principal_for` its bearer token), or 401."""
    if credentials is None:
        raise unauthenticated("a bearer token is required")
    return await principal_for(request.app, credentials.credentials)


def sees_patient_in_db(db: Session, principal: Principal, patient_id: int) -> bool:
    """Whether ``principal``'s user may see patient ``patient_id``, asked of ``db``."""
    user = db.get(User, principal.user_id)
    return user is not None and can_see_patient(db, user, patient_id)


def _sees_patient(app: FastAPI, principal: Principal, patient_id: int) -> bool:
    with app.state.record_factory() as db:
        return sees_patient_in_db(db, principal, patient_id)


async def require_patient_access(request: Request, principal: Principal, patient_id: int) -> None:
    """404 unless ``principal`` may see patient ``patient_id`` (module doc, step 2)."""
    if principal.role is Role.ADMIN or patient_id in principal.patients:
        return
    if not await asyncio.to_thread(_sees_patient, request.app, principal, patient_id):
        raise not_found("patient", patient_id)
    principal.patients.add(patient_id)


async def await_ack(answer: Future[None], timeout_s: float = ACK_WAIT_S) -> tuple[bool, str | None]:
    """Whether the device acknowledged ``answer`` within ``timeout_s`` (and the error if it
    failed), awaited on the loop."""
    t0 = time.monotonic()
    try:
        await asyncio.wait_for(asyncio.wrap_future(answer), timeout_s)
    except TimeoutError:
        return False, f"no acknowledgement within {time.monotonic() - t0:.2f} s"
    except DeviceError as err:
        return False, str(err)
    return True, None


def _write_record(
    app: FastAPI, principal: Principal, client: str | None, resource_type: str,
    resource_id: int, patient_id: int | None, detail: dict[str, Any],
    first: Callable[[], None],
) -> None:  # fmt: skip
    """The e-stop's audit entry, retried while the database is unavailable; ``first()`` is
    called once the first attempt has ended (stored or not)."""
    deadline = time.monotonic() + RECORD_RETRY_S
    while True:
        try:
            with app.state.record_factory() as db:
                user = db.get(User, principal.user_id)
                caller = audit.Caller(user, client, principal.token_id) if user else None
                audit.record(db, caller, AuditAction.UPDATE, resource_type, resource_id,
                             patient_id, detail=detail, client=client)  # fmt: skip
                db.commit()
            first()
            return
        except SQLAlchemyError as err:
            first()
            if not is_transient(err) or time.monotonic() > deadline:
                log.error("e-stop of %s %s by user %s not recorded in the audit log: %s",
                          resource_type, resource_id, principal.user_id, err)  # fmt: skip
                return
            log.warning("e-stop of %s %s: audit entry not written yet (%s); retrying",
                        resource_type, resource_id, err)  # fmt: skip
            time.sleep(RECORD_RETRY_PAUSE_S)


async def record_estop(
    app: FastAPI, principal: Principal, client: str | None, resource_type: str,
    resource_id: int, patient_id: int | None, detail: dict[str, Any],
) -> None:  # fmt: skip
    """Write the audit entry after the stop (module doc, step 4): the answer waits for the
    first attempt (at most :data:`RECORD_WAIT_S`); retries go on in the background."""
    loop = asyncio.get_running_loop()
    tried: asyncio.Future[None] = loop.create_future()

    def first() -> None:
        loop.call_soon_threadsafe(lambda: tried.done() or tried.set_result(None))

    task = asyncio.create_task(asyncio.to_thread(
        _write_record, app, principal, client, resource_type, resource_id, patient_id,
        {"action": "estop", **detail}, first,
    ))  # fmt: skip
    _background.add(task)
    task.add_done_callback(_background.discard)
    with contextlib.suppress(TimeoutError):
        await asyncio.wait_for(tried, RECORD_WAIT_S)
