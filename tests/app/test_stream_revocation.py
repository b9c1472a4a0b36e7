"""Access ends when it is revoked (issue 11 item 5): an open live stream closes with 1008
within 1 s of its token's logout, expiry or revocation by a password change, the viewer's
unassignment, the account's deactivation or the patient's account link moving; the
database backstop closes one whose revocation nobody announced within its period.

A real service (uvicorn on a port) runs a real session on a simulated-time device paced to
real time; viewers are WebSocket clients; every change goes through the API.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import json
import logging
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from datetime import datetime
from typing import Any

import httpx
import pytest
from fastapi import FastAPI
from sqlalchemy import select, update
from sqlalchemy.orm import Session

from app.auth.revocation import (
    PatientAccessRemoved,
    RevocationRegistry,
    TokensRevoked,
    UserDeactivated,
)
from app.auth.stream_guard import (
    ACCESS_REMOVED,
    DEACTIVATED,
    RECHECK_S,
    TOKEN_EXPIRED,
    TOKEN_REVOKED,
    StreamGuard,
)
from app.auth.tokens import issue_token
from app.db.base import Base, utcnow
from app.db.enums import Role, SessionState
from app.db.models import AuthToken, Patient, PatientFingerLimits, PatientTherapist, User
from app.db.session import make_engine, make_session_factory
from app.main import create_app
from app.sessions.devices import warm_emulator
from tests.app.conftest import PASSWORD, settings_for
from tests.app.live_helpers import end_live_session, live_session
from tests.app.live_server import ServerThread, Viewer, login

BOUND_S = 1.0  # the promise: closed within 1 s of the change
_names = itertools.count()


@dataclass
class Service:
    """A service on a port with one patient (``live_helpers`` reads ``app``, ``db`` and
    ``patient_id``) and the admin's token."""

    srv: ServerThread
    app: FastAPI
    patient_id: int
    admin_token: str = ""
    timings: list[tuple[str, float]] = field(default_factory=list)

    def db(self) -> Session:
        return self.app.state.session_factory()

    def user(self, role: Role, assigned: bool = True) -> tuple[int, str]:
        """A new account of ``role`` (a therapist assigned to the patient, a patient linked
        to it when ``assigned``) and the email it logs in with."""
        email = f"{role}-{next(_names)}@revocation.test"
        with self.db() as db:
            u = User(email=email, full_name=email, role=role,
                     password_hash=self.app.state.hasher.hash(PASSWORD))  # fmt: skip
            db.add(u)
            db.flush()
            if assigned and role is Role.THERAPIST:
                db.add(PatientTherapist(patient_id=self.patient_id, therapist_id=u.id))
            if assigned and role is Role.PATIENT:
                db.get(Patient, self.patient_id).account_user_id = u.id
            db.commit()
            return u.id, email

    def login(self, email: str) -> str:
        return login(self.srv.base, email, PASSWORD)

    def viewer(self, session_id: int, token: str) -> Viewer:
        """A connected viewer that has received telemetry."""
        v = Viewer(self.srv.ws_url(self.patient_id, session_id), token).start()
        v.wait_for(lambda m: m["type"] == "hello", 10.0)
        v.wait_for(lambda m: m["type"] == "telemetry", 10.0)
        return v


@contextlib.contextmanager
def _service(database_url: str, **settings: object) -> Iterator[Service]:
    # The emulator's compiled code is loaded first: loading it holds the interpreter lock
    # for a few hundred ms, which the host stall guard would take for a stalled service
    # and emergency-stop the first session.
    # The host stall guard at its longest allowed threshold: these tests share the machine
    # with other test runs, and they test access, not the guard (test_stall_guard.py does).
    warm_emulator()
    app = create_app(
        settings_for(database_url, warm_emulator=False, **settings)
    )
    with ServerThread(app) as srv:
        with app.state.session_factory() as db:
            p = db.query(Patient).filter(Patient.identifier == "REV-1").first()
            if p is None:
                p = Patient(identifier="REV-1", affected_hand="right")
                db.add(p)
                db.flush()
                db.add(PatientFingerLimits(
                    patient_id=p.id, finger="index", stroke_min_mm=5.0, stroke_max_mm=45.0,
                    mcp_min_rad=0.0, mcp_max_rad=1.2, pip_min_rad=0.0, pip_max_rad=1.4,
                    force_max_n=15.0, source="manual"))  # fmt: skip
                db.commit()
            pid = p.id
        svc = Service(srv, app, pid)
        _, admin_email = svc.user(Role.ADMIN)
        svc.admin_token = svc.login(admin_email)
        # FastAPI builds its routes' dependants at their first use, on the event loop
        # (~0.3 s here): done once now, not when a session's stall guard is watching.
        probe = Viewer(srv.ws_url(pid, 10**9), svc.admin_token).start()
        assert probe.closed.wait(10.0) and probe.close_code == 1008, probe.messages
        yield svc


@pytest.fixture(scope="module")
def service(database_url: str) -> Iterator[Service]:
    with _service(database_url) as svc:
        yield svc
        for what, ms in svc.timings:  # shown with pytest -s
            print(f"[{database_url.split(':')[0]}] {what}: {ms:.0f} ms")


@pytest.fixture
def session_id(service: Service) -> Iterator[int]:
    """A running session of the patient (on its own emulated device) for one test."""
    sid = live_session(service, SessionState.RUNNING)  # type: ignore[arg-type]
    try:
        yield sid
    finally:
        end_live_session(service, sid)  # type: ignore[arg-type]


def _closed_by(v: Viewer, since: float, reason: str, timeout_s: float = BOUND_S) -> float:
    """Assert ``v`` got ``access_revoked`` with ``reason`` and a 1008 close within
    ``timeout_s`` of ``since`` (wall clock, time.time()); returns when the message arrived,
    s after ``since``."""
    left = max(0.0, since + timeout_s - time.time())
    assert v.closed.wait(left), f"the stream was still open {timeout_s:.1f} s after the change"
    assert v.close_code == 1008, (v.close_code, json.dumps(v.messages[-2:]))
    assert v.ws is not None and v.ws.close_reason == reason
    assert v.messages[-1] == {"type": "access_revoked", "detail": reason}, v.messages[-3:]
    took = v.arrivals[-1] - since
    assert took <= timeout_s
    return took


def _still_streaming(v: Viewer, for_s: float = 1.5) -> None:
    """``v`` keeps getting telemetry for ``for_s`` more seconds and is not closed."""
    n = len(v.of_type("telemetry"))
    assert not v.closed.wait(for_s), (v.close_code, v.messages[-1:])
    assert len(v.of_type("telemetry")) >= n + 10  # 20 Hz
    v.close()


def _call(svc: Service, what: str, token: str, method: str, url: str, **kw: Any) -> float:
    """One API call by the holder of ``token``; returns when it returned (time.time())."""
    with svc.srv.client(token) as c:
        t0 = time.time()
        r = c.request(method, url, **kw)
        t1 = time.time()
    assert r.status_code < 300, r.text
    svc.timings.append((f"{what}: the API call took", (t1 - t0) * 1000))
    return t1


def _closed(svc: Service, what: str, v: Viewer, since: float, reason: str, **kw: Any) -> None:
    took = _closed_by(v, since, reason, **kw)
    svc.timings.append((f"{what}: access_revoked arrived after the call returned", took * 1000))


def test_logout_closes_the_tokens_stream_and_no_other(service: Service, session_id: int):
    _, email = service.user(Role.THERAPIST)
    token, other_token = service.login(email), service.login(email)
    v = service.viewer(session_id, token)
    same_user_other_token = service.viewer(session_id, other_token)
    done = _call(service, "logout", token, "POST", "/api/v1/auth/logout")
    _closed(service, "logout", v, done, TOKEN_REVOKED)
    _still_streaming(same_user_other_token)


def test_a_password_change_closes_every_stream_of_the_user(service: Service, session_id: int):
    _, email = service.user(Role.THERAPIST)
    _, colleague_email = service.user(Role.THERAPIST)
    token, second = service.login(email), service.login(email)
    views = [service.viewer(session_id, token), service.viewer(session_id, second)]
    colleague = service.viewer(session_id, service.login(colleague_email))
    body = {"current_password": PASSWORD, "new_password": "another horse battery"}
    done = _call(service, "password", second, "POST", "/api/v1/auth/password", json=body)
    for v in views:
        _closed(service, "password", v, done, TOKEN_REVOKED)
    _still_streaming(colleague)


def test_unassignment_closes_the_therapists_stream_not_a_colleagues(
    service: Service, session_id: int
):
    tid, email = service.user(Role.THERAPIST)
    _, colleague_email = service.user(Role.THERAPIST)
    v = service.viewer(session_id, service.login(email))
    colleague = service.viewer(session_id, service.login(colleague_email))
    url = f"/api/v1/patients/{service.patient_id}/therapists/{tid}"
    done = _call(service, "unassign", service.admin_token, "DELETE", url)
    _closed(service, "unassign", v, done, ACCESS_REMOVED)
    _still_streaming(colleague)


def test_deactivation_closes_the_accounts_streams(service: Service, session_id: int):
    uid, email = service.user(Role.THERAPIST)
    _, colleague_email = service.user(Role.THERAPIST)
    v = service.viewer(session_id, service.login(email))
    colleague = service.viewer(session_id, service.login(colleague_email))
    done = _call(service, "deactivate", service.admin_token, "PATCH", f"/api/v1/users/{uid}",
                 json={"is_active": False})  # fmt: skip
    _closed(service, "deactivate", v, done, DEACTIVATED)
    _still_streaming(colleague)


def test_unlinking_the_patient_account_closes_the_patients_stream(
    service: Service, session_id: int
):
    _, email = service.user(Role.PATIENT)
    _, therapist_email = service.user(Role.THERAPIST)
    v = service.viewer(session_id, service.login(email))
    therapist = service.viewer(session_id, service.login(therapist_email))
    url = f"/api/v1/patients/{service.patient_id}/account"
    done = _call(service, "unlink", service.admin_token, "PUT", url, json={"user_id": None})
    _closed(service, "unlink", v, done, ACCESS_REMOVED)
    _still_streaming(therapist)


def test_a_role_change_that_removes_access_closes_the_stream(service: Service, session_id: int):
    uid, email = service.user(Role.THERAPIST)
    v = service.viewer(session_id, service.login(email))
    done = _call(service, "role change", service.admin_token, "PATCH", f"/api/v1/users/{uid}",
                 json={"role": "patient"})  # fmt: skip
    _closed(service, "role change", v, done, ACCESS_REMOVED)


def test_the_backstop_closes_a_stream_revoked_only_in_the_database(
    service: Service, session_id: int
):
    uid, email = service.user(Role.THERAPIST)
    _, colleague_email = service.user(Role.THERAPIST)
    v = service.viewer(session_id, service.login(email))
    colleague = service.viewer(session_id, service.login(colleague_email))
    with service.db() as db:  # no route, no announcement
        db.execute(update(AuthToken).where(AuthToken.user_id == uid).values(revoked_at=utcnow()))
        db.commit()
    done = time.time()
    _closed(service, "backstop (from the commit)", v, done, TOKEN_REVOKED,
            timeout_s=RECHECK_S + BOUND_S)  # fmt: skip
    _still_streaming(colleague)


def test_expiry_closes_the_stream_at_expires_at(database_url: str, service: Service):
    """A token with a 3 s lifetime, from a second service on the same database configured
    so: the stream closes at its ``expires_at``, within 1 s, with no event and no request.
    (The module's service has no session live now: the second one's start-up recovery
    aborts none.)"""
    with _service(database_url, token_ttl_s=3.0) as short:
        _, email = short.user(Role.THERAPIST)
        sid = live_session(short, SessionState.RUNNING)  # type: ignore[arg-type]
        try:
            r = httpx.post(f"{short.srv.base}/api/v1/auth/login",
                           json={"email": email, "password": PASSWORD})  # fmt: skip
            assert r.status_code == 200, r.text
            expires = datetime.fromisoformat(r.json()["expires_at"]).timestamp()
            v = short.viewer(sid, r.json()["access_token"])
            assert not v.closed.is_set() and time.time() < expires - 0.5
            took = _closed_by(v, expires, TOKEN_EXPIRED)
            assert took >= -0.05, "closed before the token expired"
            service.timings.append(("expiry: access_revoked arrived after expires_at", took * 1000))
        finally:
            end_live_session(short, sid)  # type: ignore[arg-type]


# --- the registry on its own ------------------------------------------------------------


def test_a_failing_listener_is_logged_and_the_others_still_hear(caplog):
    registry = RevocationRegistry()
    heard: list[object] = []

    def broken(event: object) -> None:
        raise ValueError("listener bug")

    registry.add_listener(broken)
    registry.add_listener(heard.append)
    events = [TokensRevoked(frozenset({7})), UserDeactivated(3), PatientAccessRemoved(3, 9)]
    with caplog.at_level(logging.ERROR, logger="app.auth.revocation"):
        registry.announce(*events)
    assert heard == events
    failures = [r for r in caplog.records if r.exc_info and "listener bug" in str(r.exc_info[1])]
    assert len(failures) == 3
    registry.remove_listener(heard.append)
    registry.remove_listener(broken)
    registry.announce(UserDeactivated(4))
    assert heard == events


def test_the_announcer_never_waits_for_a_busy_event_loop(tmp_path):
    """The guard's listener only schedules the end on the stream's loop: an announcement
    made while the loop is blocked returns at once; the stream ends when the loop runs."""
    engine = make_engine(f"sqlite:///{tmp_path / 'guard.db'}")
    Base.metadata.create_all(engine)
    factory = make_session_factory(engine)
    with factory() as db:
        user = User(email="a@guard.test", full_name="a", role=Role.ADMIN, password_hash="-")
        patient = Patient(identifier="G-1", affected_hand="right")
        db.add_all([user, patient])
        db.flush()
        _, expires_at = issue_token(db, user, 3600.0)
        db.commit()
        token_id = db.scalars(select(AuthToken.id)).one()
        user_id, patient_id = user.id, patient.id
    registry = RevocationRegistry()
    guard = StreamGuard(registry, factory)
    announce_s: list[float] = []

    def announce() -> None:
        t0 = time.monotonic()
        registry.announce(TokensRevoked(frozenset({token_id})))
        announce_s.append(time.monotonic() - t0)

    async def main() -> str:
        watch = guard.open(token_id, user_id, patient_id, expires_at)
        await asyncio.sleep(0.3)  # the first database check found the token valid
        assert not watch.ended.done() and guard.open_count() == 1
        t = threading.Thread(target=announce)
        t.start()
        t.join(2.0)  # the loop is blocked meanwhile
        assert announce_s and announce_s[0] < 0.05, announce_s
        assert not watch.ended.done()  # ends on the loop, not on the announcing thread
        reason = await asyncio.wait_for(watch.ended, BOUND_S)
        guard.close(watch)
        return reason

    try:
        assert asyncio.run(main()) == TOKEN_REVOKED
        assert guard.open_count() == 0
    finally:
        engine.dispose()
