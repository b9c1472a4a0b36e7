"""A refused load-cell tare refuses the session's start: the session stays scheduled, the
fingers IDLE and the device released, like a refused EMG source; after the cause is fixed a
second start runs it (docs/safety.md "Load-cell tare", docs/service-design.md).

The device is a ``sim://`` board paced at 4 times real time; its plant's load cell gets an
offset of 12 N on the index (beyond the board's +-10 N bound, so the tare must refuse it),
then the offset is removed and the start is retried.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Iterator

import pytest
from fastapi.testclient import TestClient

from app.db.enums import Role
from app.db.models import User
from app.main import create_app
from device.contract import Mode
from device.emulator import protocol_sim
from tests.app.conftest import PASSWORD, settings_for

_n = itertools.count()
LIMITS = {"stroke_min_mm": 0.0, "stroke_max_mm": 30.0, "mcp_min_deg": 0.0, "mcp_max_deg": 80.0,
          "pip_min_deg": 0.0, "pip_max_deg": 90.0, "force_max_n": 15.0}  # fmt: skip
PROTOCOL = {"kind": "passive", "repetitions": 1, "sets": 1, "fingers": {"index": {
    "trajectory": "ramp", "from_stroke_mm": 5.0, "to_stroke_mm": 15.0, "speed_mm_s": 10.0,
    "hold_s": 0.5}}}  # fmt: skip


@pytest.fixture
def clinic(tmp_path) -> Iterator[tuple]:
    app = create_app(settings_for(f"sqlite:///{tmp_path / 'tare.db'}"))
    with TestClient(app) as c:
        with app.state.session_factory() as db:
            for key, role in (("admin", Role.ADMIN), ("therapist", Role.THERAPIST)):
                db.add(User(email=f"{key}@tare.test", full_name=key, role=role,
                            password_hash=app.state.hasher.hash(PASSWORD)))  # fmt: skip
            db.commit()

        def login(who: str) -> dict:
            r = c.post("/api/v1/auth/login", json={"email": f"{who}@tare.test",
                                                   "password": PASSWORD})  # fmt: skip
            return {"Authorization": f"Bearer {r.json()['access_token']}"}

        h = login("therapist")
        p = c.post("/api/v1/patients", headers=h,
                   json={"identifier": "TARE-1", "affected_hand": "left"})  # fmt: skip
        pid = p.json()["id"]
        base = f"/api/v1/patients/{pid}"
        assert c.put(f"{base}/limits/index", headers=h, json=LIMITS).status_code == 200
        m = c.post(f"{base}/finger-measurements", headers=h,
                   json={"finger": "index", "proximal_mm": 50.0, "middle_mm": 30.0})  # fmt: skip
        assert m.status_code == 201, m.text
        url = f"sim://tare-{next(_n)}?rate=4"
        r = c.post("/api/v1/devices", headers=login("admin"), json={
            "serial": f"TARE-{next(_n)}", "fingers_fitted": ["index", "middle", "ring", "little"],
            "connection_url": url})  # fmt: skip
        assert r.status_code == 201, r.text
        rx = c.post(f"{base}/prescriptions", headers=h, json={"name": "rx", "protocol": PROTOCOL})
        assert rx.status_code == 201, rx.text
        body = {"prescription_id": rx.json()["id"], "device_id": r.json()["id"]}
        s = c.post(f"{base}/sessions", headers=h, json=body)
        assert s.status_code == 201, s.text
        yield c, app, h, f"{base}/sessions/{s.json()['id']}", r.json()["id"], url


def test_a_refused_tare_leaves_the_session_scheduled_and_a_retry_starts_it(clinic):
    c, app, h, session, device_id, url = clinic
    plant = protocol_sim.lookup(url).link.twin.plant
    plant.inject(0, load_offset_n=12.0)  # index: beyond the +-10 N the tare accepts

    r = c.post(f"{session}/start", headers=h, json={})
    assert r.status_code == 409, r.text
    problem = r.json()
    assert problem["type"].endswith("tare-refused"), problem
    assert problem["errors"][0]["type"] == "device.tare", problem
    assert problem["errors"][0]["field"] == "device.load_cell.index", problem
    assert "index" in problem["detail"] and "10" in problem["detail"], problem["detail"]
    s = c.get(session, headers=h).json()
    assert s["state"] == "scheduled" and s["started_at"] is None, s
    events = c.get(f"{session}/events", headers=h).json()
    assert not [e for e in events["items"] if e["kind"] == "state"], events
    assert app.state.sessions.live_ids() == []
    conn = app.state.sessions.hub.connection(device_id)
    assert conn is not None and conn.holder is None  # released for the next start
    sample = conn.device.latest()
    assert sample is not None and sample.fingers[0].raw.mode is Mode.IDLE
    assert sample.fingers[0].raw.pwm == 0.0
    assert conn.device.configured()[0].load_offset_n == 0.0  # nothing applied

    plant.inject(0, load_offset_n=2.0)  # the cause fixed: an offset the tare can take
    r = c.post(f"{session}/start", headers=h, json={})
    assert r.status_code == 200, r.text
    assert conn.device.configured()[0].load_offset_n == pytest.approx(2.0, abs=0.1)
    deadline = time.monotonic() + 60.0
    while (s := c.get(session, headers=h).json())["state"] not in ("completed", "aborted"):
        assert time.monotonic() < deadline, s
        time.sleep(0.1)
    assert s["state"] == "completed", s["abort_reason"]
