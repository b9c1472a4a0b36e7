"""CRUD flows through HTTP, as a therapist and an administrator would run them."""

from __future__ import annotations

from importlib import resources

import pytest

from tests.app.conftest import World
from tests.app.factories import DEVICE_BODY, LIMITS_BODY, calibration_readings, ramp_protocol


def _ok(r, status: int = 200) -> dict:
    assert r.status_code == status, r.text
    return r.json() if r.content else {}


@pytest.fixture(scope="module")
def clinic(world: World) -> dict:
    """A patient registered by the therapist, with index limits and a device."""
    w = world
    t = w.headers("therapist")
    patient = _ok(
        w.client.post(
            "/api/v1/patients",
            headers=t,
            json={
                "identifier": "FLOW-1",
                "affected_hand": "right",
                "diagnosis": "stroke, 3 months",
            },
        ),
        201,
    )
    _ok(w.client.put(f"/api/v1/patients/{patient['id']}/limits/index", headers=t, json=LIMITS_BODY))
    device = _ok(
        w.client.post(
            "/api/v1/devices",
            headers=w.headers("admin"),
            json={**DEVICE_BODY, "serial": "FLOW-DEV"},
        ),
        201,
    )
    return {"patient": patient, "device": device, "base": f"/api/v1/patients/{patient['id']}"}


def test_a_therapist_who_registers_a_patient_is_assigned_and_can_edit_it(world, clinic):
    p = clinic["patient"]
    assert p["therapist_ids"] == [world.users["therapist"].id]
    r = _ok(
        world.client.patch(
            clinic["base"], headers=world.headers("therapist"), json={"notes": "prefers mornings"}
        )
    )
    assert r["notes"] == "prefers mornings" and r["diagnosis"] == "stroke, 3 months"
    again = _ok(world.client.get(clinic["base"], headers=world.headers("therapist")))
    assert again["notes"] == "prefers mornings"


def test_duplicate_identifiers_serials_and_emails_conflict(world, clinic):
    t, a = world.headers("therapist"), world.headers("admin")
    r = world.client.post(
        "/api/v1/patients", headers=t, json={"identifier": "FLOW-1", "affected_hand": "left"}
    )
    assert r.status_code == 409 and r.json()["type"] == "urn:exohand:problem:conflict"
    r = world.client.post("/api/v1/devices", headers=a, json={**DEVICE_BODY, "serial": "FLOW-DEV"})
    assert r.status_code == 409
    body = {
        "email": "THERAPIST@test.local",
        "full_name": "x",
        "role": "therapist",
        "password": "long enough password",
    }
    assert world.client.post("/api/v1/users", headers=a, json=body).status_code == 409


def test_admin_assigns_and_unassigns_a_therapist_and_links_the_patient_account(world, clinic):
    a, base = world.headers("admin"), clinic["base"]
    other = world.users["other_therapist"].id
    r = _ok(world.client.put(f"{base}/therapists/{other}", headers=a))
    assert other in r["therapist_ids"]
    assert world.client.get(base, headers=world.headers("other_therapist")).status_code == 200
    r = _ok(world.client.delete(f"{base}/therapists/{other}", headers=a))
    assert other not in r["therapist_ids"]
    assert world.client.get(base, headers=world.headers("other_therapist")).status_code == 404
    # only patient accounts can be linked, and each to one patient record
    r = world.client.put(f"{base}/account", headers=a, json={"user_id": other})
    assert r.status_code == 422 and r.json()["errors"][0]["field"] == "body.user_id"
    r = world.client.put(f"{base}/account", headers=a, json={"user_id": world.users["patient"].id})
    assert r.status_code == 409  # already linked to P-1


def test_devices_crud_and_pagination(world):
    a = world.headers("admin")
    for i in range(3):
        _ok(
            world.client.post(
                "/api/v1/devices", headers=a, json={**DEVICE_BODY, "serial": f"PAGE-{i}"}
            ),
            201,
        )
    page = _ok(world.client.get("/api/v1/devices", headers=a, params={"limit": 2, "offset": 1}))
    assert len(page["items"]) == 2 and page["total"] >= 3
    assert (page["limit"], page["offset"]) == (2, 1)
    dev = page["items"][0]
    r = _ok(
        world.client.patch(
            f"/api/v1/devices/{dev['id']}",
            headers=a,
            json={"connection_url": "socket://127.0.0.1:7000", "fingers_fitted": ["index"]},
        )
    )
    assert r["connection_url"] == "socket://127.0.0.1:7000" and r["fingers_fitted"] == ["index"]
    _ok(world.client.delete(f"/api/v1/devices/{dev['id']}", headers=a), 204)
    assert world.client.get(f"/api/v1/devices/{dev['id']}", headers=a).status_code == 404
    r = world.client.get("/api/v1/devices", headers=a, params={"limit": 0})
    assert r.status_code == 422 and r.json()["errors"][0]["loc"] == ["query", "limit"]


def test_measurement_then_calibration_is_solved_compared_and_accepted(world, clinic):
    t, base = world.headers("therapist"), clinic["base"]
    m = _ok(
        world.client.post(
            f"{base}/finger-measurements",
            headers=t,
            json={"finger": "index", "proximal_mm": 56.0, "middle_mm": 25.0},
        ),
        201,
    )
    body = {
        **calibration_readings(55.0, noise_stroke_mm=0.05, noise_q_b_deg=0.1),
        "measurement_id": m["id"],
        "device_id": clinic["device"]["id"],
    }
    cal = _ok(world.client.post(f"{base}/calibrations", headers=t, json=body), 201)
    assert cal["status"] == "accepted" and cal["rejection_reason"] is None
    assert cal["estimated_proximal_mm"] == pytest.approx(55.0, abs=0.5)
    assert cal["manual_proximal_mm"] == 56.0
    assert cal["deviation_from_manual_mm"] == pytest.approx(-1.0, abs=0.5)
    assert len(cal["samples"]["stroke_mm"]) == 20
    listed = _ok(world.client.get(f"{base}/calibrations", headers=t))
    assert listed["items"][0]["id"] == cal["id"]
    # limits derived from this calibration are recorded with their source
    lim = _ok(
        world.client.put(
            f"{base}/limits/index", headers=t, json={**LIMITS_BODY, "calibration_id": cal["id"]}
        )
    )
    assert lim["source"] == "calibration" and lim["calibration_id"] == cal["id"]


def test_implausible_calibrations_are_stored_as_rejected_with_the_reason(world, clinic):
    t, base = world.headers("therapist"), clinic["base"]
    tiny = _ok(
        world.client.post(f"{base}/calibrations", headers=t, json=calibration_readings(36.0)), 201
    )
    assert tiny["status"] == "rejected" and "population range" in tiny["rejection_reason"]
    shaky = _ok(
        world.client.post(
            f"{base}/calibrations", headers=t, json=calibration_readings(55.0, noise_stroke_mm=1.0)
        ),
        201,
    )
    assert shaky["status"] == "rejected" and "unstable readings" in shaky["rejection_reason"]
    # a rejected calibration cannot be the source of limits
    r = world.client.put(
        f"{base}/limits/index", headers=t, json={**LIMITS_BODY, "calibration_id": tiny["id"]}
    )
    assert r.status_code == 422 and r.json()["errors"][0]["field"] == "body.calibration_id"


@pytest.mark.parametrize("finger", ["middle", "ring", "little"])
def test_calibration_needs_the_fingers_linkage_geometry(world, clinic, finger):
    """Refused with the field while ``device/geometry/data/<finger>.json`` is absent,
    evaluated and stored once it exists (the readings are the index finger's)."""
    has_geometry = (resources.files("device.geometry") / "data" / f"{finger}.json").is_file()
    r = world.client.post(
        f"{clinic['base']}/calibrations",
        headers=world.headers("therapist"),
        json={**calibration_readings(55.0), "finger": finger},
    )
    if has_geometry:
        assert r.status_code == 201 and r.json()["finger"] == finger
    else:
        assert r.status_code == 422
        assert [(e["field"], e["type"]) for e in r.json()["errors"]] == [
            ("body.finger", "geometry.missing")
        ]


def test_emg_calibration_template_prescription_session_flow(world, clinic):
    t, base = world.headers("therapist"), clinic["base"]
    emg = _ok(
        world.client.post(
            f"{base}/emg-calibrations",
            headers=t,
            json={"channel_count": 8, "data": {"mvc": [1.0] * 8}, "quality_score": 0.9},
        ),
        201,
    )
    assert _ok(world.client.get(f"{base}/emg-calibrations/{emg['id']}", headers=t))["data"] == {
        "mvc": [1.0] * 8
    }
    tpl = _ok(
        world.client.post(
            "/api/v1/protocol-templates",
            headers=t,
            json={"name": "flow ramp", "protocol": ramp_protocol()},
        ),
        201,
    )
    rx = _ok(
        world.client.post(
            f"{base}/prescriptions",
            headers=t,
            json={"name": "from template", "template_id": tpl["id"]},
        ),
        201,
    )
    assert rx["protocol"] == tpl["protocol"] and rx["kind"] == "passive"
    mirrored = {
        "kind": "emg_mirrored",
        "emg_calibration_id": emg["id"],
        "gain": 1.5,
        "fingers": ["index"],
        "duration_s": 300,
    }
    rx2 = _ok(
        world.client.post(
            f"{base}/prescriptions", headers=t, json={"name": "mirror", "protocol": mirrored}
        ),
        201,
    )
    s = _ok(
        world.client.post(
            f"{base}/sessions",
            headers=t,
            json={
                "prescription_id": rx["id"],
                "device_id": clinic["device"]["id"],
                "scheduled_for": "2030-01-01T09:00:00+01:00",
            },
        ),
        201,
    )
    assert s["state"] == "scheduled" and s["protocol"] == rx["protocol"]
    assert s["scheduled_for"] == "2030-01-01T08:00:00Z" and s["telemetry_rate_hz"] == 20.0
    # the session keeps its snapshot when the prescription changes
    _ok(
        world.client.patch(
            f"{base}/prescriptions/{rx['id']}",
            headers=t,
            json={"protocol": ramp_protocol(12.0, 30.0)},
        )
    )
    again = _ok(world.client.get(f"{base}/sessions/{s['id']}", headers=t))
    assert again["protocol"]["fingers"]["index"]["from_stroke_mm"] == 10.0
    cancelled = _ok(
        world.client.post(
            f"{base}/sessions/{s['id']}/cancel", headers=t, json={"reason": "patient ill"}
        )
    )
    assert cancelled["state"] == "aborted" and cancelled["abort_reason"] == "patient ill"
    events = _ok(world.client.get(f"{base}/sessions/{s['id']}/events", headers=t))
    assert [e["kind"] for e in events["items"]] == ["state"]
    r = world.client.post(f"{base}/sessions/{s['id']}/cancel", headers=t, json={"reason": "x"})
    assert r.status_code == 409
    # retired prescriptions cannot be scheduled
    _ok(
        world.client.patch(
            f"{base}/prescriptions/{rx2['id']}", headers=t, json={"status": "retired"}
        )
    )
    r = world.client.post(f"{base}/sessions", headers=t, json={"prescription_id": rx2["id"]})
    assert r.status_code == 422 and r.json()["errors"][0]["type"] == "prescription.retired"
    listed = _ok(world.client.get(f"{base}/prescriptions", headers=t, params={"status": "active"}))
    assert [p["id"] for p in listed["items"]] == [rx["id"]]


def test_a_device_without_the_fingers_cannot_run_the_session(world, clinic):
    t, base = world.headers("therapist"), clinic["base"]
    dev = _ok(
        world.client.post(
            "/api/v1/devices",
            headers=world.headers("admin"),
            json={**DEVICE_BODY, "serial": "MIDDLE-ONLY", "fingers_fitted": ["middle"]},
        ),
        201,
    )
    rx = _ok(
        world.client.post(
            f"{base}/prescriptions", headers=t, json={"name": "idx", "protocol": ramp_protocol()}
        ),
        201,
    )
    r = world.client.post(
        f"{base}/sessions", headers=t, json={"prescription_id": rx["id"], "device_id": dev["id"]}
    )
    assert r.status_code == 422
    assert r.json()["errors"] == [
        {
            "loc": ["body", "device_id"],
            "field": "body.device_id",
            "message": "device lacks finger components: index",
            "type": "device.finger",
        }
    ]


def test_login_logout_and_password_change(world):
    user = world.add_user("pwchange", "therapist")
    token = world.login(user.email)
    h = {"Authorization": f"Bearer {token}"}
    me = _ok(world.client.get("/api/v1/auth/me", headers=h))
    assert me["email"] == user.email and "password_hash" not in me
    r = world.client.post(
        "/api/v1/auth/password",
        headers=h,
        json={"current_password": "wrong", "new_password": "new password 123"},
    )
    assert r.status_code == 422 and r.json()["errors"][0]["field"] == "body.current_password"
    r = world.client.post(
        "/api/v1/auth/password",
        headers=h,
        json={"current_password": "correct horse battery", "new_password": "new password 123"},
    )
    assert r.status_code == 204
    assert world.client.get("/api/v1/auth/me", headers=h).status_code == 401
    token2 = world.login(user.email, "new password 123")
    h2 = {"Authorization": f"Bearer {token2}"}
    assert world.client.post("/api/v1/auth/logout", headers=h2).status_code == 204
    assert world.client.get("/api/v1/auth/me", headers=h2).status_code == 401


def test_users_are_listed_by_role_without_password_hashes(world):
    page = _ok(
        world.client.get(
            "/api/v1/users", headers=world.headers("admin"), params={"role": "patient"}
        )
    )
    assert page["items"] and {u["role"] for u in page["items"]} == {"patient"}
    assert all("password_hash" not in u for u in page["items"])


def test_patient_list_pages_searches_and_shows_each_role_its_own(world):
    a, t = world.headers("admin"), world.headers("therapist")
    made = [
        _ok(world.client.post("/api/v1/patients", headers=t, json={
            "identifier": f"LIST-{k}", "affected_hand": "left",
            "diagnosis": "tetraplegia C6" if k % 2 else "stroke"}), 201)["id"]
        for k in range(5)
    ]  # fmt: skip
    everyone = _ok(world.client.get("/api/v1/patients", headers=a, params={"limit": 200}))
    mine = _ok(world.client.get("/api/v1/patients", headers=t, params={"limit": 200}))
    assert everyone["total"] == len(everyone["items"]) > mine["total"] == len(mine["items"])
    assert set(made) <= {p["id"] for p in mine["items"]}
    assert all(world.users["therapist"].id in p["therapist_ids"] for p in mine["items"])
    ids = [p["identifier"] for p in everyone["items"]]
    assert ids == sorted(ids)
    page = _ok(world.client.get("/api/v1/patients", headers=a, params={"limit": 2, "offset": 1}))
    assert [p["identifier"] for p in page["items"]] == ids[1:3]
    assert page["total"] == everyone["total"]
    past = _ok(world.client.get("/api/v1/patients", headers=a, params={"offset": 10_000}))
    assert past["items"] == [] and past["total"] == everyone["total"]
    found = _ok(world.client.get("/api/v1/patients", headers=t, params={"q": "TETRA"}))
    assert {p["id"] for p in found["items"]} == set(made[1::2]) and found["total"] == 2
    none = _ok(world.client.get("/api/v1/patients", headers=t, params={"q": "LIST-", "offset": 9}))
    assert none == {"items": [], "total": 5, "limit": 50, "offset": 9}
    own = _ok(world.client.get("/api/v1/patients", headers=world.headers("patient")))
    assert [p["id"] for p in own["items"]] == [world.patient_id] and own["total"] == 1
    assert _ok(world.client.get("/api/v1/patients", headers=world.headers("other_therapist"),
                                params={"q": "LIST-"}))["total"] == 0  # fmt: skip
