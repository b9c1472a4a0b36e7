"""Every endpoint, tried by every role and by an anonymous client.

The matrix is generated from the app's routes: an endpoint missing from ``POLICY`` fails
the test, so a new endpoint cannot ship without a declared policy. Each request gets fresh
objects (a device to delete, a session to cancel, ...) so no request depends on another.
Allowed callers must succeed (2xx); others get 401 (anonymous), 403 (role) or 404 (a patient
they may not see: its existence is not revealed).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from datetime import timedelta
from typing import Any

import pytest
from sqlalchemy import select

from app.auth.tokens import digest, issue_token
from app.db.base import utcnow
from app.db.enums import Role, SessionState
from app.db.models import (
    AuthToken,
    Device,
    EmgCalibration,
    FingerCalibration,
    FingerMeasurement,
    Prescription,
    ProtocolTemplate,
    TherapySession,
    User,
)
from app.main import create_app
from device.contract import FingerLimits
from tests.app.conftest import PASSWORD, ROLES, World
from tests.app.factories import DEVICE_BODY, LIMITS_BODY, calibration_readings, ramp_protocol
from tests.app.live_helpers import (
    calibration_run,
    end_calibration_run,
    end_live_session,
    live_session,
    sim_device,
)

ALL = frozenset(ROLES)
CARE = frozenset({"admin", "therapist"})
READ = frozenset({"admin", "therapist", "patient"})
STAFF = frozenset({"admin", "therapist", "other_therapist"})
ADMIN = frozenset({"admin"})

# (allowed roles, anonymous allowed, the code a caller of a role not allowed gets)
PUBLIC = ("public",)
POLICY: dict[tuple[str, str], tuple[Any, ...]] = {
    ("GET", "/api/v1/health"): PUBLIC,
    ("POST", "/api/v1/auth/login"): PUBLIC,
    ("POST", "/api/v1/auth/logout"): ("self", ALL),
    ("GET", "/api/v1/auth/me"): ("role", ALL),
    ("POST", "/api/v1/auth/password"): ("self", ALL),
    ("GET", "/api/v1/users"): ("role", ADMIN),
    ("POST", "/api/v1/users"): ("role", ADMIN),
    ("GET", "/api/v1/users/{user_id}"): ("role", ADMIN),
    ("PATCH", "/api/v1/users/{user_id}"): ("role", ADMIN),
    ("GET", "/api/v1/devices"): ("role", STAFF),
    ("POST", "/api/v1/devices"): ("role", ADMIN),
    ("GET", "/api/v1/devices/{device_id}"): ("role", STAFF),
    ("PATCH", "/api/v1/devices/{device_id}"): ("role", ADMIN),
    ("DELETE", "/api/v1/devices/{device_id}"): ("role", ADMIN),
    ("POST", "/api/v1/devices/{device_id}/estop"): ("role", STAFF),
    ("GET", "/api/v1/patients"): ("role", ALL),  # filtered: see test_lists_show_only_...
    ("POST", "/api/v1/patients"): ("role", STAFF),
    ("GET", "/api/v1/patients/{patient_id}"): ("patient", READ),
    ("PATCH", "/api/v1/patients/{patient_id}"): ("patient", CARE),
    ("PUT", "/api/v1/patients/{patient_id}/therapists/{therapist_id}"): ("role", ADMIN),
    ("DELETE", "/api/v1/patients/{patient_id}/therapists/{therapist_id}"): ("role", ADMIN),
    ("PUT", "/api/v1/patients/{patient_id}/account"): ("role", ADMIN),
    ("GET", "/api/v1/patients/{patient_id}/finger-measurements"): ("patient", READ),
    ("POST", "/api/v1/patients/{patient_id}/finger-measurements"): ("patient", CARE),
    ("GET", "/api/v1/patients/{patient_id}/finger-measurements/{measurement_id}"): (
        "patient",
        READ,
    ),
    ("GET", "/api/v1/patients/{patient_id}/calibrations"): ("patient", READ),
    ("POST", "/api/v1/patients/{patient_id}/calibrations"): ("patient", CARE),
    ("GET", "/api/v1/patients/{patient_id}/calibrations/{calibration_id}"): ("patient", READ),
    ("GET", "/api/v1/patients/{patient_id}/limits"): ("patient", READ),
    ("PUT", "/api/v1/patients/{patient_id}/limits/{finger}"): ("patient", CARE),
    ("GET", "/api/v1/patients/{patient_id}/emg-calibrations"): ("patient", READ),
    ("POST", "/api/v1/patients/{patient_id}/emg-calibrations"): ("patient", CARE),
    ("GET", "/api/v1/patients/{patient_id}/emg-calibrations/{emg_calibration_id}"): (
        "patient",
        READ,
    ),
    ("GET", "/api/v1/protocol-templates"): ("role", STAFF),
    ("POST", "/api/v1/protocol-templates"): ("role", STAFF),
    ("GET", "/api/v1/protocol-templates/{template_id}"): ("role", STAFF),
    ("PATCH", "/api/v1/protocol-templates/{template_id}"): ("role", STAFF),
    ("DELETE", "/api/v1/protocol-templates/{template_id}"): ("role", STAFF),
    ("GET", "/api/v1/patients/{patient_id}/prescriptions"): ("patient", READ),
    ("POST", "/api/v1/patients/{patient_id}/prescriptions"): ("patient", CARE),
    ("POST", "/api/v1/patients/{patient_id}/prescriptions/validate"): ("patient", CARE),
    ("GET", "/api/v1/patients/{patient_id}/prescriptions/{prescription_id}"): ("patient", READ),
    ("PATCH", "/api/v1/patients/{patient_id}/prescriptions/{prescription_id}"): ("patient", CARE),
    ("GET", "/api/v1/patients/{patient_id}/sessions"): ("patient", READ),
    ("POST", "/api/v1/patients/{patient_id}/sessions"): ("patient", CARE),
    ("GET", "/api/v1/patients/{patient_id}/sessions/{session_id}"): ("patient", READ),
    ("GET", "/api/v1/patients/{patient_id}/sessions/{session_id}/events"): ("patient", READ),
    ("GET", "/api/v1/patients/{patient_id}/sessions/{session_id}/telemetry"): ("patient", READ),
    ("POST", "/api/v1/patients/{patient_id}/sessions/{session_id}/cancel"): ("patient", CARE),
    ("POST", "/api/v1/patients/{patient_id}/sessions/{session_id}/start"): ("patient", READ),
    ("POST", "/api/v1/patients/{patient_id}/sessions/{session_id}/pause"): ("patient", READ),
    ("POST", "/api/v1/patients/{patient_id}/sessions/{session_id}/resume"): ("patient", READ),
    ("POST", "/api/v1/patients/{patient_id}/sessions/{session_id}/stop"): ("patient", READ),
    ("POST", "/api/v1/patients/{patient_id}/sessions/{session_id}/estop"): ("patient", READ),
    ("GET", "/api/v1/patients/{patient_id}/sessions/{session_id}/live"): ("patient", READ),
    ("GET", "/api/v1/patients/{patient_id}/sessions/{session_id}/summary"): ("patient", READ),
    ("GET", "/api/v1/patients/{patient_id}/trends"): ("patient", READ),
    ("POST", "/api/v1/patients/{patient_id}/calibration-runs"): ("patient", CARE),
    ("POST", "/api/v1/patients/{patient_id}/calibration-runs/{run_id}/capture"): (
        "patient",
        CARE,
    ),
    ("GET", "/api/v1/patients/{patient_id}/calibration-runs/{run_id}"): ("patient", CARE),
    ("POST", "/api/v1/patients/{patient_id}/calibration-runs/{run_id}/accept"): (
        "patient",
        CARE,
    ),
    ("DELETE", "/api/v1/patients/{patient_id}/calibration-runs/{run_id}"): ("patient", CARE),
    ("GET", "/api/v1/audit-events"): ("role", ADMIN),
    ("GET", "/api/v1/linkage/{finger}"): ("role", ALL),
    ("GET", "/api/v1/patients/{patient_id}/reports/progress"): ("patient", READ),
    ("GET", "/api/v1/patients/{patient_id}/reports/progress.pdf"): ("patient", READ),
    ("GET", "/api/v1/patients/{patient_id}/reports/sessions.csv"): ("patient", READ),
    ("GET", "/api/v1/patients/{patient_id}/reports/fhir"): ("patient", READ),
}


def api_endpoints() -> list[tuple[str, str]]:
    """Every (method, path) the app serves under /api/, read from its OpenAPI document
    (which FastAPI builds from the registered routes; none is hidden from it)."""
    paths = create_app().openapi()["paths"]
    return sorted(
        (method.upper(), path)
        for path, ops in paths.items()
        if path.startswith("/api/")
        for method in ops
    )


def test_every_endpoint_has_a_declared_policy():
    endpoints = set(api_endpoints())
    assert endpoints - set(POLICY) == set(), "declare the access policy of new endpoints"
    assert set(POLICY) - endpoints == set(), "policy lists endpoints that no longer exist"


def expected_status(policy: tuple[Any, ...], role: str) -> int | None:
    """None: the call must succeed (2xx); otherwise the exact refusal code."""
    kind = policy[0]
    if kind == "public":
        return None
    if role == "anonymous":
        return 401
    allowed = policy[1]
    if role in allowed:
        return None
    if kind == "patient" and role in {"other_therapist", "other_patient"}:
        return 404  # the patient is not visible to them at all
    return 403


_serial = itertools.count()
# Session endpoints that act on a session in a given state (None: scheduled, with a device).
LIVE_STATES: dict[str, SessionState | None] = {
    "start": None,
    "pause": SessionState.RUNNING,
    "resume": SessionState.PAUSED,
    "stop": SessionState.RUNNING,
    "estop": SessionState.RUNNING,
}


class Fresh:
    """Builds the path parameters and body of one request, creating objects it will touch."""

    def __init__(self, w: World) -> None:
        self.w = w
        self.n = next(_serial)
        self.live: list[int] = []
        self.runs: list[int] = []

    def cleanup(self) -> None:
        """End the live sessions and calibration runs the request left (devices free)."""
        for sid in self.live:
            end_live_session(self.w, sid)
        for run_id in self.runs:
            end_calibration_run(self.w, run_id)
        self.w.app.state.calibration_runs.close()  # and any a request began

    def run(self, path: str = "") -> int:
        """A run holding its finger; for ``/accept`` one captured with derived limits
        (the capture's evaluation is not what the access matrix tests)."""
        run_id = calibration_run(self.w)
        self.runs.append(run_id)
        if path.endswith("/accept"):
            runs = self.w.app.state.calibration_runs
            run = runs.get(run_id)
            runs._release(run, "captured")
            limits = FingerLimits(5.0, 45.0, 0.0, 1.2, 0.0, 1.4, 15.0)  # as matrix_world's
            runs.captured(run, self.params("/{calibration_id}")["calibration_id"], limits)
        return run_id

    def _add(self, row: Any) -> int:
        with self.w.db() as db:
            db.add(row)
            db.commit()
            return row.id

    def user(self, role: Role) -> int:
        return self.w.add_user(f"fresh{self.n}-{role}", role).id

    def prescription(self) -> int:
        return self._add(
            Prescription(
                patient_id=self.w.patient_id, name="rx", kind="passive", params=ramp_protocol()
            )
        )

    def session(self, path: str) -> int:
        """A session in the state the endpoint acts on (live ones on an emulated device)."""
        action = path.rsplit("/", 1)[-1]
        if action in LIVE_STATES:
            sid = live_session(self.w, LIVE_STATES[action])
            self.live.append(sid)
            with self.w.db() as db:  # of the patient's own prescription: they may control it
                db.get(TherapySession, sid).prescription_id = self.prescription()
                db.commit()
            return sid
        return self._add(TherapySession(patient_id=self.w.patient_id, protocol=ramp_protocol()))

    def run_body(self) -> dict[str, Any]:
        """A calibration to begin on a new emulated device (at a short stroke: quick)."""
        mid = self._add(
            FingerMeasurement(patient_id=self.w.patient_id, finger="index", proximal_mm=50.0,
                              middle_mm=30.0)
        )  # fmt: skip
        return {"finger": "index", "device_id": sim_device(self.w), "measurement_id": mid,
                "calibration_stroke_mm": 6.0}  # fmt: skip

    def params(self, path: str) -> dict[str, Any]:
        pid = self.w.patient_id
        makers: dict[str, Callable[[], Any]] = {
            "patient_id": lambda: pid,
            "user_id": lambda: self.user(Role.THERAPIST),
            "therapist_id": lambda: self.user(Role.THERAPIST),
            "finger": lambda: "index",
            "device_id": lambda: self._add(Device(**{**DEVICE_BODY, "serial": f"D{self.n}"})),
            "template_id": lambda: self._add(
                ProtocolTemplate(name=f"t{self.n}", kind="passive", params=ramp_protocol())
            ),
            "measurement_id": lambda: self._add(
                FingerMeasurement(patient_id=pid, finger="index", proximal_mm=55.0, middle_mm=25.0)
            ),
            "calibration_id": lambda: self._add(
                FingerCalibration(
                    patient_id=pid,
                    finger="index",
                    calibration_stroke_mm=20.0,
                    c2_stop_mm=20.0,
                    raw_samples={"stroke_mm": [20.0], "q_B_rad": [-2.0]},
                    stroke_spread_mm=0.0,
                    q_b_spread_rad=0.0,
                    status="rejected",
                    rejection_reason="test",
                )
            ),
            "emg_calibration_id": lambda: self._add(
                EmgCalibration(patient_id=pid, channel_count=8, data={}, quality_score=0.9)
            ),
            "prescription_id": self.prescription,
            "session_id": lambda: self.session(path),
            "run_id": lambda: self.run(path),
        }
        names = [seg[1:-1] for seg in path.split("/") if seg.startswith("{")]
        return {name: makers[name]() for name in names}

    def body(self, method: str, path: str) -> dict[str, Any] | None:
        short = path.removeprefix("/api/v1")
        bodies: dict[tuple[str, str], Callable[[], dict[str, Any]]] = {
            ("POST", "/auth/login"): lambda: {"email": "admin@test.local", "password": PASSWORD},
            ("POST", "/auth/password"): lambda: {
                "current_password": PASSWORD,
                "new_password": "a brand new password",
            },
            ("POST", "/users"): lambda: {
                "email": f"new{self.n}@test.local",
                "full_name": "N",
                "role": "therapist",
                "password": "long enough pw",
            },
            ("PATCH", "/users/{user_id}"): lambda: {"full_name": "Renamed"},
            ("POST", "/devices"): lambda: {**DEVICE_BODY, "serial": f"NEW{self.n}"},
            ("PATCH", "/devices/{device_id}"): lambda: {"label": "bench 2"},
            ("POST", "/patients"): lambda: {"identifier": f"N-{self.n}", "affected_hand": "left"},
            ("PATCH", "/patients/{patient_id}"): lambda: {"notes": f"note {self.n}"},
            ("PUT", "/patients/{patient_id}/account"): lambda: {
                "user_id": self.w.users["patient"].id
            },
            ("POST", "/patients/{patient_id}/finger-measurements"): lambda: {
                "finger": "index",
                "proximal_mm": 55.0,
                "middle_mm": 25.0,
            },
            ("POST", "/patients/{patient_id}/calibrations"): lambda: calibration_readings(55.0),
            ("PUT", "/patients/{patient_id}/limits/{finger}"): lambda: dict(LIMITS_BODY),
            ("POST", "/patients/{patient_id}/emg-calibrations"): lambda: {
                "channel_count": 8,
                "data": {"rms": [1.0] * 8},
                "quality_score": 0.8,
            },
            ("POST", "/protocol-templates"): lambda: {
                "name": f"tpl{self.n}",
                "protocol": ramp_protocol(),
            },
            ("PATCH", "/protocol-templates/{template_id}"): lambda: {"description": "d"},
            ("POST", "/patients/{patient_id}/prescriptions"): lambda: {
                "name": "rx",
                "protocol": ramp_protocol(),
            },
            ("POST", "/patients/{patient_id}/prescriptions/validate"): lambda: {
                "protocol": ramp_protocol()
            },
            ("PATCH", "/patients/{patient_id}/prescriptions/{prescription_id}"): lambda: {
                "name": "renamed"
            },
            ("POST", "/patients/{patient_id}/sessions"): lambda: {
                "prescription_id": self.prescription()
            },
            ("POST", "/patients/{patient_id}/sessions/{session_id}/cancel"): lambda: {
                "reason": "patient unwell"
            },
            ("POST", "/patients/{patient_id}/sessions/{session_id}/start"): lambda: {},
            ("POST", "/patients/{patient_id}/calibration-runs"): self.run_body,
            ("POST", "/patients/{patient_id}/calibration-runs/{run_id}/capture"): lambda: {
                "hold_s": 0.2,
                "apply_limits": False,
            },
            ("POST", "/patients/{patient_id}/sessions/{session_id}/stop"): lambda: {
                "note": "patient tired"
            },
        }
        maker = bodies.get((method, short))
        return None if maker is None else maker()


CALLERS = ("anonymous", *ROLES)


@pytest.mark.parametrize("method,path", sorted(POLICY))
def test_endpoint_access_for_every_caller(matrix_world: World, method: str, path: str):
    w = matrix_world
    policy = POLICY[(method, path)]
    # A refused request touches nothing, so the refused callers of an endpoint whose target
    # is a live session or calibration (an emulated device each) share one target.
    shared: tuple[Fresh, str] | None = None
    for caller in CALLERS:
        refused = expected_status(policy, caller) is not None
        if refused and needs_device(path) and shared is not None:
            fresh, url = shared
        else:
            fresh = Fresh(w)
            url = path.format(**fresh.params(path))
            if refused and needs_device(path):
                shared = (fresh, url)
        body = fresh.body(method, path)
        headers = w.headers(caller)
        if policy[0] == "self" and caller != "anonymous":
            # logout and password change end the caller's tokens: use a throwaway account
            role = w.users[caller].role
            user = w.add_user(f"self{fresh.n}-{caller}", role)
            headers = {"Authorization": f"Bearer {w.login(user.email)}"}
        r = w.client.request(method, url, json=body, headers=headers)
        if not (refused and needs_device(path)):
            fresh.cleanup()
        want = expected_status(policy, caller)
        if want is None:
            assert 200 <= r.status_code < 300, f"{caller} {method} {url}: {r.status_code} {r.text}"
        else:
            assert r.status_code == want, f"{caller} {method} {url}: {r.status_code} {r.text}"
            assert r.headers["content-type"].startswith("application/problem+json")
    if shared is not None:
        shared[0].cleanup()


def needs_device(path: str) -> bool:
    """Whether the endpoint's target is a live session or a calibration run."""
    return "{run_id}" in path or path.rsplit("/", 1)[-1] in LIVE_STATES


def test_lists_show_only_what_the_caller_may_see(world: World):
    def ids(who: str) -> set[int]:
        r = world.client.get("/api/v1/patients", headers=world.headers(who))
        assert r.status_code == 200
        return {p["id"] for p in r.json()["items"]}

    p, q = world.patient_id, world.other_patient_id
    assert {p, q} <= ids("admin")
    assert p in ids("therapist") and q not in ids("therapist")
    assert q in ids("other_therapist") and p not in ids("other_therapist")
    assert ids("patient") == {p}
    assert ids("other_patient") == {q}


def test_a_deactivated_account_loses_access_at_once(world: World):
    user = world.add_user("leaver", Role.THERAPIST)
    token = world.login(user.email)
    h = {"Authorization": f"Bearer {token}"}
    assert world.client.get("/api/v1/auth/me", headers=h).status_code == 200
    r = world.client.patch(
        f"/api/v1/users/{user.id}", json={"is_active": False}, headers=world.headers("admin")
    )
    assert r.status_code == 200
    assert world.client.get("/api/v1/auth/me", headers=h).status_code == 401
    r = world.client.post("/api/v1/auth/login", json={"email": user.email, "password": PASSWORD})
    assert r.status_code == 401


def test_garbage_and_expired_tokens_are_refused(world: World):
    r = world.client.get("/api/v1/auth/me", headers={"Authorization": "Bearer not-a-token"})
    assert r.status_code == 401
    with world.db() as db:
        token, _ = issue_token(db, db.get(User, world.users["therapist"].id), ttl_s=60.0)
        db.commit()
    h = {"Authorization": f"Bearer {token}"}
    assert world.client.get("/api/v1/auth/me", headers=h).status_code == 200
    with world.db() as db:
        row = db.scalars(select(AuthToken).where(AuthToken.token_sha256 == digest(token))).one()
        row.expires_at = utcnow() - timedelta(seconds=1)
        db.commit()
    r = world.client.get("/api/v1/auth/me", headers=h)
    assert r.status_code == 401 and r.headers["www-authenticate"] == "Bearer"
    assert "expired" in r.json()["detail"]
