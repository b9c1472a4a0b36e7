"""Every read of patient data and every change leaves an audit entry (routes enumerated)."""

from __future__ import annotations

import pytest
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from app.db.enums import AuditAction
from app.db.models import AuditEvent
from tests.app.conftest import PASSWORD, World
from tests.app.test_role_isolation import POLICY, Fresh

AUDITED = sorted(k for k, v in POLICY.items() if v[0] != "public")
DRY_RUNS = {("POST", "/api/v1/patients/{patient_id}/prescriptions/validate")}  # reads limits


def _entries_after(w: World, last_id: int) -> list[AuditEvent]:
    with w.db() as db:
        return list(
            db.scalars(select(AuditEvent).where(AuditEvent.id > last_id).order_by(AuditEvent.id))
        )


def _entries_after_in(db: Session, last_id: int) -> list[AuditEvent]:
    """Entries after ``last_id`` loaded in ``db`` (their patient links load on access)."""
    return list(
        db.scalars(select(AuditEvent).where(AuditEvent.id > last_id).order_by(AuditEvent.id))
    )


def _last_id(w: World) -> int:
    with w.db() as db:
        return db.scalar(select(func.max(AuditEvent.id))) or 0


@pytest.mark.parametrize("method,path", AUDITED)
def test_patient_reads_and_all_changes_are_audited(matrix_world: World, method: str, path: str):
    w = matrix_world
    caller = "therapist" if POLICY[(method, path)][0] == "patient" else "admin"
    fresh = Fresh(w)
    url = path.format(**fresh.params(path))
    body = fresh.body(method, path)
    headers = w.headers(caller)
    user_id = w.users[caller].id
    if POLICY[(method, path)][0] == "self":
        user = w.add_user(f"audit{fresh.n}", w.users[caller].role)
        headers, user_id = {"Authorization": f"Bearer {w.login(user.email)}"}, user.id
    before = _last_id(w)
    r = w.client.request(method, url, json=body, headers=headers)
    fresh.cleanup()
    assert 200 <= r.status_code < 300, r.text
    mine = [e for e in _entries_after(w, before) if e.actor_user_id == user_id]
    touches_patient = "{patient_id}" in path
    if method == "GET" or (method, path) in DRY_RUNS:
        if touches_patient:
            assert any(
                e.action is AuditAction.READ and e.patient_id == w.patient_id for e in mine
            ), f"read of {url} not audited"
        elif path.startswith("/api/v1/users"):
            assert any(e.action is AuditAction.READ and e.resource_type == "user" for e in mine)
        elif path == "/api/v1/patients":
            seen = {p["id"] for p in r.json()["items"]}
            with w.db() as db:
                reads = [
                    set(e.patient_ids)
                    for e in _entries_after_in(db, before)
                    if e.actor_user_id == user_id and e.action is AuditAction.READ
                ]
            assert seen and reads == [seen], "one read entry naming every patient listed"
    else:
        changes = [
            e
            for e in mine
            if e.action
            in {AuditAction.CREATE, AuditAction.UPDATE, AuditAction.DELETE, AuditAction.LOGOUT}
        ]
        assert changes, f"{method} {url} changed something without an audit entry"
        if touches_patient:
            assert all(e.patient_id == w.patient_id for e in changes)


def test_a_patient_reading_their_own_record_is_audited(world: World):
    before = _last_id(world)
    r = world.client.get(f"/api/v1/patients/{world.patient_id}", headers=world.headers("patient"))
    assert r.status_code == 200
    (entry,) = _entries_after(world, before)
    assert (
        entry.actor_user_id,
        entry.actor_role,
        entry.action,
        entry.resource_type,
        entry.patient_id,
    ) == (world.users["patient"].id, "patient", "read", "patient", world.patient_id)


def test_a_refused_read_changes_nothing_and_a_failed_login_is_audited(world: World):
    before = _last_id(world)
    r = world.client.get(
        f"/api/v1/patients/{world.patient_id}", headers=world.headers("other_therapist")
    )
    assert r.status_code == 404
    assert _entries_after(world, before) == []
    r = world.client.post(
        "/api/v1/auth/login", json={"email": "therapist@test.local", "password": PASSWORD + "x"}
    )
    assert r.status_code == 401
    (entry,) = _entries_after(world, before)
    assert entry.action is AuditAction.LOGIN_FAILED and entry.actor_user_id is None
    assert entry.detail == {"email": "therapist@test.local"}


def test_the_audit_log_is_listed_newest_first_and_filtered_by_patient(world: World):
    world.client.get(f"/api/v1/patients/{world.other_patient_id}", headers=world.headers("admin"))
    r = world.client.get(
        "/api/v1/audit-events",
        headers=world.headers("admin"),
        params={"patient_id": world.other_patient_id, "limit": 5},
    )
    assert r.status_code == 200
    page = r.json()
    assert page["total"] >= 1 and len(page["items"]) <= 5
    assert all(world.other_patient_id in e["patient_ids"] for e in page["items"])
    ids = [e["id"] for e in page["items"]]
    assert ids == sorted(ids, reverse=True)


def test_who_read_a_patient_when_includes_the_list_reads_that_showed_it(world: World):
    """The reader's patient filter finds a patient's own reads and every list read that
    showed the patient (one entry per list request), with who and when; a list that did
    not show the patient is not among them."""
    w = world
    before = _last_id(w)
    listed = w.client.get("/api/v1/patients", headers=w.headers("admin"))
    assert {w.patient_id, w.other_patient_id} <= {p["id"] for p in listed.json()["items"]}
    own = w.client.get("/api/v1/patients", headers=w.headers("other_therapist"))
    assert [p["id"] for p in own.json()["items"]] == [w.other_patient_id]
    w.client.get(f"/api/v1/patients/{w.patient_id}", headers=w.headers("therapist"))
    r = w.client.get(
        "/api/v1/audit-events",
        headers=w.headers("admin"),
        params={"patient_id": w.patient_id, "action": "read", "limit": 200},
    )
    assert r.status_code == 200, r.text
    new = [e for e in r.json()["items"] if e["id"] > before]
    who = [(e["actor_user_id"], e["resource_type"]) for e in new]
    assert who == [(w.users["therapist"].id, "patient"), (w.users["admin"].id, "patient")]
    single, listing = new
    assert single["patient_id"] == w.patient_id and single["patient_ids"] == [w.patient_id]
    assert listing["patient_id"] is None  # a list read concerns several patients
    assert {w.patient_id, w.other_patient_id} <= set(listing["patient_ids"])
    assert listing["detail"]["ids"] == [p["id"] for p in listed.json()["items"]]
    assert all(e["occurred_at"] for e in new)
    with w.db() as db:  # one entry per list request, not one per patient row
        entries = [e for e in _entries_after_in(db, before) if e.resource_type == "patient"]
        assert [(e.actor_user_id, len(e.patient_ids)) for e in entries] == [
            (w.users["admin"].id, len(listed.json()["items"])),
            (w.users["other_therapist"].id, 1),
            (w.users["therapist"].id, 1),
        ]


def test_a_session_summary_read_is_one_read_entry_naming_the_session(world: World):
    from app.db.models import TherapySession
    from tests.app.factories import ramp_protocol

    with world.db() as db:
        s = TherapySession(patient_id=world.patient_id, protocol=ramp_protocol())
        db.add(s)
        db.commit()
        sid = s.id
    before = _last_id(world)
    url = f"/api/v1/patients/{world.patient_id}/sessions/{sid}/summary"
    r = world.client.get(url, headers=world.headers("therapist"))
    assert r.status_code == 200, r.text
    [entry] = _entries_after(world, before)
    assert (entry.action, entry.resource_type, entry.resource_id, entry.patient_id) == (
        AuditAction.READ, "session_summary", str(sid), world.patient_id)  # fmt: skip
    assert entry.actor_user_id == world.users["therapist"].id and entry.detail == {}
