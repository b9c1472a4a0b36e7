"""The e-stop reaches the device before anything touches the database, and works while the
database is unavailable (``docs/safety.md``, "Emergency stop path").

The database is made unavailable by pointing both of the service's session factories at a
server that refuses connections (what a crashed PostgreSQL or an unreachable host looks
like to the service); the session's own telemetry writer keeps its pool.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager

import pytest
from sqlalchemy import create_engine, select
from sqlalchemy.orm import sessionmaker

from app.db.models import AuditEvent
from tests.app.station import Station, open_station

UNREACHABLE = "postgresql+psycopg://postgres@127.0.0.1:1/none?connect_timeout=1"


@pytest.fixture(scope="module")
def station(database_url: str) -> Iterator[Station]:
    with open_station(database_url) as st:
        yield st


@contextmanager
def database_down(station: Station) -> Iterator[None]:
    state = station.app.state
    saved = state.session_factory, state.record_factory
    dead = sessionmaker(create_engine(UNREACHABLE, pool_pre_ping=False))
    state.session_factory = state.record_factory = dead
    try:
        yield
    finally:
        state.session_factory, state.record_factory = saved


def _estops(station: Station, resource_type: str, resource_id: int) -> list[AuditEvent]:
    with station.app.state.record_factory() as db:
        rows = db.scalars(select(AuditEvent).where(
            AuditEvent.resource_type == resource_type,
            AuditEvent.resource_id == str(resource_id))).all()  # fmt: skip
        return [r for r in rows if r.detail.get("action") == "estop"]


def _wait_recorded(station: Station, resource_type: str, resource_id: int) -> AuditEvent:
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline:
        found = _estops(station, resource_type, resource_id)
        if found:
            return found[0]
        time.sleep(0.1)
    raise AssertionError(f"the e-stop of {resource_type} {resource_id} was never recorded")


def test_the_device_estop_works_while_the_database_is_unavailable(station: Station):
    device_id = station.add_device(f"DOWN-DEV-{time.monotonic_ns()}")
    sid = station.live(device_id)
    watch = station.watch(device_id)
    with station.http() as c:  # the therapist's console has been reading (token known)
        assert c.get(station.base).status_code == 200
    with database_down(station), station.http() as c:
        assert c.get(station.base).status_code == 503  # the database really is down
        t0 = time.monotonic()
        r = c.post(f"/api/v1/devices/{device_id}/estop")
        took = time.monotonic() - t0
        assert r.status_code == 200, r.text
        body = r.json()
        assert body["connected"] and body["device_acknowledged"] and body["session_id"] == sid
        assert took < 0.5, took
        assert watch.first_safe_after(t0) < 0.2
    # the audit entry written once the database is back (retried in the background)
    entry = _wait_recorded(station, "device", device_id)
    assert entry.actor_user_id is not None and entry.detail["device_acknowledged"] is True
    assert station.wait_end(sid)["state"] == "aborted"


def test_the_session_estop_works_while_the_database_is_unavailable(station: Station):
    device_id = station.add_device(f"DOWN-SES-{time.monotonic_ns()}")
    sid = station.live(device_id)
    watch = station.watch(device_id)
    for who in ("therapist", "patient"):
        with station.http(who) as c:
            assert c.get(station.base).status_code == 200
    with database_down(station), station.http("patient") as c:
        t0 = time.monotonic()
        r = c.post(f"{station.base}/sessions/{sid}/estop")
        took = time.monotonic() - t0
        assert r.status_code == 200, r.text
        assert r.json()["device_acknowledged"] is True and took < 0.5, (r.text, took)
        assert watch.first_safe_after(t0) < 0.2
    entry = _wait_recorded(station, "therapy_session", sid)
    assert entry.patient_id == station.patient_id
    assert station.wait_end(sid)["state"] == "aborted"


def test_the_estop_reaches_the_device_before_any_database_call(station: Station):
    """With the database fine, the device's e-stop frame is queued before the first
    statement the request makes (the audit entry comes afterwards)."""
    from sqlalchemy import event

    device_id = station.add_device(f"ORDER-{time.monotonic_ns()}")
    sid = station.live(device_id)
    with station.http() as c:
        assert c.get(station.base).status_code == 200
    order: list[str] = []
    dev = station.device(device_id)
    real_estop = dev.estop

    def estop():
        order.append("device")
        return real_estop()

    def statement(*_a):
        order.append("sql")

    dev.estop = estop
    engines = (station.app.state.engine, station.app.state.record_engine)
    for e in engines:
        event.listen(e, "before_cursor_execute", statement)
    try:
        with station.http() as c:
            r = c.post(f"{station.base}/sessions/{sid}/estop")
        assert r.status_code == 200
        time.sleep(0.3)
    finally:
        for e in engines:
            event.remove(e, "before_cursor_execute", statement)
        del dev.estop
    assert order and order[0] == "device", order
    assert "sql" in order  # recorded afterwards


def test_an_estop_with_an_unknown_token_is_refused(station: Station):
    with station.srv.client("not-a-token") as c:
        r = c.post(f"{station.base}/sessions/1/estop")
        assert r.status_code == 401
        r = c.post("/api/v1/devices/1/estop")
        assert r.status_code == 401


def test_a_patient_cannot_estop_another_patients_session(station: Station):
    device_id = station.add_device(f"OTHER-{time.monotonic_ns()}")
    sid = station.live(device_id)
    with station.http() as c:
        other = c.post("/api/v1/patients", json={"identifier": f"OTHER-{sid}",
                                                 "affected_hand": "left"}).json()["id"]
    with station.http("patient") as c:  # the session under another patient's path
        r = c.post(f"/api/v1/patients/{other}/sessions/{sid}/estop")
        assert r.status_code == 404, r.text
        r = c.post(f"/api/v1/devices/{device_id}/estop")
        assert r.status_code == 403, r.text
    assert station.session(sid)["state"] == "running"
    station.end(sid)
