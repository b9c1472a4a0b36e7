"""A patient at home starts, pauses, resumes and stops the sessions of their own
prescriptions, on the device their therapist scheduled; nothing else (issue 6, home use)."""

from __future__ import annotations

from sqlalchemy import select

from app.db.enums import SessionState
from app.db.models import AuditEvent, Prescription, TherapySession
from tests.app.conftest import World
from tests.app.factories import ramp_protocol
from tests.app.live_helpers import end_live_session, live_session, sim_device


def _own_session(w: World, patient_id: int | None = None) -> int:
    """A scheduled session of a prescription of the patient, on a fresh emulated device."""
    pid = patient_id or w.patient_id
    sid = live_session(w, None, pid)
    with w.db() as db:
        rx = Prescription(patient_id=pid, name="home rx", kind="passive", params=ramp_protocol())
        db.add(rx)
        db.flush()
        db.get(TherapySession, sid).prescription_id = rx.id
        db.commit()
    return sid


def _url(w: World, sid: int, action: str, patient_id: int | None = None) -> str:
    return f"/api/v1/patients/{patient_id or w.patient_id}/sessions/{sid}/{action}"


def _audit(w: World, sid: int) -> list[tuple[str, str, str]]:
    with w.db() as db:
        rows = db.scalars(
            select(AuditEvent)
            .where(AuditEvent.resource_type == "therapy_session",
                   AuditEvent.resource_id == str(sid))
            .order_by(AuditEvent.id)
        ).all()  # fmt: skip
        return [(r.detail.get("action"), r.detail.get("by"), r.actor_role) for r in rows
                if r.detail.get("action")]  # fmt: skip


def test_the_patient_runs_their_own_session_start_to_stop_and_every_step_is_audited(
    matrix_world: World,
):
    w = matrix_world
    sid = _own_session(w)
    h = w.headers("patient")
    try:
        r = w.client.post(_url(w, sid, "start"), json={}, headers=h)
        assert r.status_code == 200, r.text
        assert r.json()["state"] == "running"
        for action, state in (("pause", "paused"), ("resume", "running")):
            r = w.client.post(_url(w, sid, action), headers=h)
            assert r.status_code == 200, r.text
            assert r.json()["state"] == state
        r = w.client.post(_url(w, sid, "stop"), json={"note": "tired"}, headers=h)
        assert r.status_code == 200, r.text
        assert r.json()["state"] == "completed"
    finally:
        end_live_session(w, sid)
    steps = _audit(w, sid)
    assert steps == [(a, "patient", "patient") for a in ("start", "pause", "resume", "stop")]


def test_a_patient_cannot_move_the_session_to_another_device(matrix_world: World):
    w = matrix_world
    sid = _own_session(w)
    other_device = sim_device(w)
    r = w.client.post(_url(w, sid, "start"), json={"device_id": other_device},
                      headers=w.headers("patient"))  # fmt: skip
    assert r.status_code == 403, r.text
    assert "device their therapist chose" in r.json()["detail"]
    with w.db() as db:
        s = db.get(TherapySession, sid)
        assert s.state is SessionState.SCHEDULED and s.device_id != other_device
    assert _audit(w, sid) == []


def test_a_session_without_a_prescription_of_theirs_stays_with_the_staff(matrix_world: World):
    w = matrix_world
    sid = live_session(w, None)  # scheduled by the service, no prescription
    r = w.client.post(_url(w, sid, "start"), json={}, headers=w.headers("patient"))
    assert r.status_code == 403, r.text
    assert "own prescriptions" in r.json()["detail"]
    r = w.client.post(_url(w, sid, "start"), json={}, headers=w.headers("therapist"))
    try:
        assert r.status_code == 200, r.text  # staff still may
        for action in ("resume", "stop"):
            r = w.client.post(_url(w, sid, action), json={}, headers=w.headers("patient"))
            assert r.status_code == 403, r.text
        r = w.client.post(_url(w, sid, "pause"), headers=w.headers("patient"))
        assert r.status_code == 200, r.text  # holding the fingers is always allowed
    finally:
        end_live_session(w, sid)


def test_another_patients_session_does_not_exist_for_them(matrix_world: World):
    w = matrix_world
    with w.db() as db:
        rx = Prescription(patient_id=w.other_patient_id, name="theirs", kind="passive",
                          params=ramp_protocol())  # fmt: skip
        s = TherapySession(patient_id=w.other_patient_id, protocol=ramp_protocol())
        db.add_all([rx, s])
        db.flush()
        s.prescription_id = rx.id
        db.commit()
        sid = s.id
    for pid in (w.other_patient_id, w.patient_id):
        r = w.client.post(_url(w, sid, "start", pid), json={}, headers=w.headers("patient"))
        assert r.status_code == 404, r.text
    with w.db() as db:
        assert db.get(TherapySession, sid).state is SessionState.SCHEDULED
