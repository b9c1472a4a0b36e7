"""Bad input never yields a 500 (issue 11): ids out of the columns' range, NUL characters,
NaN / Infinity, booleans for numbers, oversized bodies, absurd linkage queries and
malformed live-stream messages are each answered with a 4xx problem document naming what
was wrong, on SQLite and on PostgreSQL (32-bit INTEGER ids, no NUL in text, no NaN in
JSON)."""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from contextlib import suppress
from typing import Any

import httpx
import pytest
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

from app.db.enums import SessionState
from app.db.models import EmgCalibration, TherapySession
from app.main import create_app
from app.sessions.devices import warm_emulator
from tests.app.conftest import World, settings_for
from tests.app.factories import LIMITS_BODY, calibration_readings, ramp_protocol
from tests.app.live_helpers import end_live_session, live_session
from tests.app.live_server import ServerThread

PROBLEM = "application/problem+json"
HUGE_IDS = [2**31, 2**63, 2**64]
MIRRORED = {
    "kind": "emg_mirrored",
    "emg_calibration_id": 1,
    "gain": 1.0,
    "fingers": ["index"],
    "duration_s": 60.0,
}
HAPTIC = {
    "kind": "haptic",
    "repetitions": 3,
    "fingers": {
        "index": {
            "contact_mcp_deg": 30.0,
            "contact_pip_deg": 40.0,
            "stiffness_mcp_nmm_per_rad": 100.0,
            "stiffness_pip_nmm_per_rad": 100.0,
        }
    },
}


def problem(r: httpx.Response, status: int) -> dict[str, Any]:
    """The problem document of ``r``, asserting its status and media type."""
    assert r.status_code == status, r.text
    assert r.headers["content-type"] == PROBLEM, r.headers
    doc = r.json()
    assert doc["status"] == status
    return doc


def fields(doc: dict[str, Any]) -> list[str]:
    return [e["field"] for e in doc["errors"]]


def raw(w: World, method: str, url: str, text: str, who: str = "admin") -> httpx.Response:
    """``text`` sent verbatim as a JSON body (NaN tokens, lone surrogates)."""
    headers = {**w.headers(who), "content-type": "application/json"}
    return w.client.request(
        method, url, content=text.encode("utf-8", "surrogatepass"), headers=headers
    )


@pytest.fixture(scope="module")
def base(world: World) -> str:
    return f"/api/v1/patients/{world.patient_id}"


@pytest.fixture(scope="module")
def served(world: World, database_url: str) -> Iterator[ServerThread]:
    """A second service on the same database, served by uvicorn on a loopback port (the
    world's app runs under the TestClient; its lifespan is not started twice). As in
    test_stream_revocation.py: the emulator's code is loaded and the stream route's
    dependants built before any session runs (both hold the interpreter for a few hundred
    ms, which the host stall guard, at its longest threshold here, would take for a stall)."""
    warm_emulator()
    app = create_app(settings_for(database_url, warm_emulator=False))
    with ServerThread(app) as server:
        server.token = world.tokens["therapist"]  # type: ignore[attr-defined]
        with connect(server.ws_url(world.patient_id, 2**31 - 1), open_timeout=10.0) as probe:
            probe.send(json.dumps({"token": server.token}))
            with suppress(ConnectionClosed):
                while True:
                    probe.recv(timeout=10.0)
        yield server


# --- 1. ids and offsets beyond the INTEGER columns --------------------------------------------

PATH_IDS = [
    ("GET", "/api/v1/patients/{id}", "path.patient_id"),
    ("GET", "/api/v1/users/{id}", "path.user_id"),
    ("PATCH", "/api/v1/users/{id}", "path.user_id"),
    ("GET", "/api/v1/devices/{id}", "path.device_id"),
    ("DELETE", "/api/v1/devices/{id}", "path.device_id"),
    ("POST", "/api/v1/devices/{id}/estop", "path.device_id"),
    ("GET", "/api/v1/protocol-templates/{id}", "path.template_id"),
    ("DELETE", "/api/v1/protocol-templates/{id}", "path.template_id"),
    ("GET", "{base}/finger-measurements/{id}", "path.measurement_id"),
    ("GET", "{base}/calibrations/{id}", "path.calibration_id"),
    ("GET", "{base}/calibration-runs/{id}", "path.run_id"),
    ("GET", "{base}/emg-calibrations/{id}", "path.emg_calibration_id"),
    ("GET", "{base}/prescriptions/{id}", "path.prescription_id"),
    ("GET", "{base}/sessions/{id}", "path.session_id"),
    ("GET", "{base}/sessions/{id}/summary", "path.session_id"),
    ("POST", "{base}/sessions/{id}/estop", "path.session_id"),
    ("GET", "{base}/sessions/{id}/telemetry", "path.session_id"),
    ("PUT", "{base}/therapists/{id}", "path.therapist_id"),
    ("DELETE", "{base}/therapists/{id}", "path.therapist_id"),
    ("GET", "/api/v1/patients/{id}/trends", "path.patient_id"),
    ("GET", "/api/v1/patients/{id}/reports/progress", "path.patient_id"),
]


@pytest.mark.parametrize("ident", HUGE_IDS)
@pytest.mark.parametrize(("method", "template", "field"), PATH_IDS)
def test_path_ids_beyond_32_bits_are_422(world, base, method, template, field, ident):
    url = template.format(base=base, id=ident)
    body = {} if method in ("PATCH",) else None
    r = world.client.request(method, url, headers=world.headers("admin"), json=body)
    assert field in fields(problem(r, 422))


@pytest.mark.parametrize("value", HUGE_IDS)
@pytest.mark.parametrize(
    ("url", "param"),
    [
        ("/api/v1/patients", "offset"),
        ("/api/v1/patients", "limit"),
        ("/api/v1/users", "offset"),
        ("/api/v1/devices", "offset"),
        ("/api/v1/protocol-templates", "offset"),
        ("/api/v1/audit-events", "offset"),
        ("/api/v1/audit-events", "patient_id"),
        ("/api/v1/audit-events", "actor_user_id"),
        ("{base}/sessions", "offset"),
        ("{base}/prescriptions", "offset"),
    ],
)
def test_query_ids_and_offsets_beyond_32_bits_are_422(world, base, url, param, value):
    r = world.client.get(
        url.format(base=base), params={param: value}, headers=world.headers("admin")
    )
    assert f"query.{param}" in fields(problem(r, 422))


def test_the_largest_offset_is_a_valid_empty_page(world):
    r = world.client.get(
        "/api/v1/patients", params={"offset": 2**31 - 1}, headers=world.headers("admin")
    )
    assert r.status_code == 200, r.text
    assert r.json()["items"] == [] and r.json()["total"] >= 2


def _body_id_cases(base: str, ident: int) -> list[tuple[str, str, dict[str, Any], str]]:
    return [
        (
            "POST",
            f"{base}/calibrations",
            {**calibration_readings(50.0), "device_id": ident},
            "body.device_id",
        ),
        (
            "POST",
            f"{base}/calibrations",
            {**calibration_readings(50.0), "measurement_id": ident},
            "body.measurement_id",
        ),
        (
            "POST",
            f"{base}/calibration-runs",
            {"finger": "index", "device_id": ident, "measurement_id": 1},
            "body.device_id",
        ),
        (
            "POST",
            f"{base}/calibration-runs",
            {"finger": "index", "device_id": 1, "measurement_id": ident},
            "body.measurement_id",
        ),
        (
            "PUT",
            f"{base}/limits/index",
            {**LIMITS_BODY, "calibration_id": ident},
            "body.calibration_id",
        ),
        ("PUT", f"{base}/account", {"user_id": ident}, "body.user_id"),
        ("POST", f"{base}/prescriptions", {"name": "rx", "template_id": ident}, "body.template_id"),
        (
            "POST",
            f"{base}/prescriptions",
            {"name": "rx", "protocol": {**MIRRORED, "emg_calibration_id": ident}},
            "body.protocol.emg_calibration_id",
        ),
        (
            "POST",
            f"{base}/prescriptions/validate",
            {"protocol": {**MIRRORED, "emg_calibration_id": ident}},
            "body.protocol.emg_calibration_id",
        ),
        (
            "POST",
            "/api/v1/protocol-templates",
            {"name": "t", "protocol": {**MIRRORED, "emg_calibration_id": ident}},
            "body.protocol.emg_calibration_id",
        ),
        ("POST", f"{base}/sessions", {"prescription_id": ident}, "body.prescription_id"),
        ("POST", f"{base}/sessions", {"prescription_id": 1, "device_id": ident}, "body.device_id"),
        ("POST", f"{base}/sessions/1/start", {"device_id": ident}, "body.device_id"),
    ]


@pytest.mark.parametrize("ident", HUGE_IDS)
def test_ids_beyond_32_bits_in_bodies_are_422(world, base, ident):
    for method, url, body, field in _body_id_cases(base, ident):
        r = world.client.request(method, url, headers=world.headers("admin"), json=body)
        assert field in fields(problem(r, 422)), (method, url)


def test_ids_below_one_in_bodies_are_422(world, base):
    for method, url, body, field in _body_id_cases(base, 0):
        r = world.client.request(method, url, headers=world.headers("admin"), json=body)
        assert field in fields(problem(r, 422)), (method, url)


# --- 2. NUL characters (and text that is not Unicode) -----------------------------------------


def test_a_nul_in_the_login_email_is_422_naming_it(world):
    for email in ("admin\u0000@test.local", "\u0000@x", "admin@test.local\u0000"):
        r = world.client.post("/api/v1/auth/login", json={"email": email, "password": "x"})
        doc = problem(r, 422)
        assert fields(doc) == ["body.email"]
        assert doc["errors"][0]["type"] == "string_nul"
    r = world.client.post(
        "/api/v1/auth/login", json={"email": "admin@test.local", "password": "pass\u0000word"}
    )
    assert fields(problem(r, 422)) == ["body.password"]


def _nul_body_cases(w: World, base: str) -> list[tuple[str, str, dict[str, Any], str]]:
    n = "\u0000"
    return [
        (
            "POST",
            "/api/v1/patients",
            {"identifier": "NUL-1", "affected_hand": "right", "notes": f"a{n}b"},
            "body.notes",
        ),
        (
            "POST",
            "/api/v1/patients",
            {"identifier": "NUL-2", "affected_hand": "right", "diagnosis": n},
            "body.diagnosis",
        ),
        ("PATCH", base, {"diagnosis": f"stroke{n}"}, "body.diagnosis"),
        (
            "POST",
            "/api/v1/users",
            {
                "email": "n@x.y",
                "full_name": f"N{n}",
                "role": "therapist",
                "password": "long enough password",
            },
            "body.full_name",
        ),
        (
            "POST",
            "/api/v1/devices",
            {"serial": "NUL-DEV", "fingers_fitted": ["index"], "connection_url": f"emulator://{n}"},
            "body.connection_url",
        ),
        (
            "POST",
            "/api/v1/protocol-templates",
            {"name": f"t{n}", "protocol": ramp_protocol()},
            "body.name",
        ),
        (
            "POST",
            f"{base}/finger-measurements",
            {"finger": "index", "proximal_mm": 50.0, "middle_mm": 30.0, "notes": n},
            "body.notes",
        ),
        (
            "POST",
            f"{base}/emg-calibrations",
            {"channel_count": 2, "data": {"label": f"x{n}"}, "quality_score": 0.9},
            "body.data.label",
        ),
        (
            "POST",
            f"{base}/emg-calibrations",
            {"channel_count": 2, "data": {"nested": [{"deep": [n]}]}, "quality_score": 0.9},
            "body.data.nested.0.deep.0",
        ),
        (
            "POST",
            f"{base}/emg-calibrations",
            {"channel_count": 2, "data": {f"key{n}": 1.0}, "quality_score": 0.9},
            f"body.data.key{n}",
        ),
        (
            "POST",
            f"{base}/prescriptions",
            {"name": "rx", "notes": n, "protocol": ramp_protocol()},
            "body.notes",
        ),
        ("POST", f"{base}/sessions/1/cancel", {"reason": f"r{n}"}, "body.reason"),
        ("POST", f"{base}/sessions/1/stop", {"note": n}, "body.note"),
    ]


def test_a_nul_in_any_body_string_is_422_naming_the_field(world, base):
    for method, url, body, field in _nul_body_cases(world, base):
        r = world.client.request(method, url, headers=world.headers("admin"), json=body)
        doc = problem(r, 422)
        assert field in fields(doc), (url, doc)
        assert "string_nul" in [e["type"] for e in doc["errors"]]


def test_a_nul_in_a_query_or_path_parameter_is_422_naming_it(world, base):
    a = world.headers("admin")
    for url, params, field in [
        ("/api/v1/patients", {"q": "P\u0000"}, "query.q"),
        ("/api/v1/users", {"role": "\u0000"}, "query.role"),
        ("/api/v1/audit-events", {"action": "read\u0000"}, "query.action"),
        (f"{base}/sessions", {"state": "\u0000"}, "query.state"),
        ("/api/v1/linkage/in%00dex", {}, "path.finger"),
        (f"{base}/trends", {"finger": "index\u0000"}, "query.finger"),
        (f"{base}/sessions/1/telemetry", {"from_s": "1\u0000"}, "query.from_s"),
    ]:
        r = world.client.get(url, params=params, headers=a)
        assert field in fields(problem(r, 422)), url


def test_an_unknown_query_parameter_is_422_naming_it(world, base):
    a = world.headers("admin")
    for url, params in [
        ("/api/v1/patients", {"ofset": "10"}),
        ("/api/v1/audit-events", {"patient": "1", "limit": "5"}),
        ("/api/v1/linkage/index", {"pose": "extension", "proximal": "50"}),
        (f"{base}/sessions", {"status": "running"}),
    ]:
        r = world.client.get(url, params=params, headers=a)
        doc = problem(r, 422)
        unknown = [e["field"] for e in doc["errors"] if e["type"] == "extra_forbidden"]
        assert len(unknown) == 1 and unknown[0].startswith("query."), (url, doc)
    r = world.client.get("/api/v1/patients", params={"q": "P", "limit": 5, "offset": 0}, headers=a)
    assert r.status_code == 200, r.text


def test_lone_surrogates_are_422_not_a_database_error(world, base):
    r = raw(
        world,
        "POST",
        "/api/v1/patients",
        '{"identifier": "SUR-1", "affected_hand": "left", "notes": "x\\ud800y"}',
    )
    doc = problem(r, 422)
    assert fields(doc) == ["body.notes"] and doc["errors"][0]["type"] == "string_unicode"


def test_clean_text_is_still_stored(world):
    r = world.client.post(
        "/api/v1/patients",
        headers=world.headers("admin"),
        json={
            "identifier": "CLEAN-1",
            "affected_hand": "left",
            "notes": "naïve café \u2014 ok \U0001f600",
        },
    )
    assert r.status_code == 201, r.text
    assert r.json()["notes"] == "naïve café \u2014 ok \U0001f600"


# --- 3. NaN and Infinity, free-form documents included ----------------------------------------


@pytest.mark.parametrize("token", ["NaN", "Infinity", "-Infinity", "1e999"])
def test_non_finite_numbers_are_422_everywhere(world, base, token):
    haptic = json.dumps(HAPTIC).replace('"contact_mcp_deg": 30.0', f'"contact_mcp_deg": {token}')
    cases = [
        (
            "POST",
            "/api/v1/protocol-templates",
            f'{{"name": "h-{token}", "protocol": {haptic}}}',
            "body.protocol.fingers.index.contact_mcp_deg",
        ),
        (
            "POST",
            f"{base}/prescriptions",
            f'{{"name": "h", "protocol": {haptic}}}',
            "body.protocol.fingers.index.contact_mcp_deg",
        ),
        (
            "POST",
            f"{base}/emg-calibrations",
            f'{{"channel_count": 2, "data": {{"baseline": [1.0, {token}]}}, "quality_score": 0.9}}',
            "body.data.baseline.1",
        ),
        (
            "POST",
            f"{base}/emg-calibrations",
            f'{{"channel_count": 2, "data": {{"a": {{"b": {{"c": {token}}}}}}}, '
            '"quality_score": 0.9}',
            "body.data.a.b.c",
        ),
        (
            "POST",
            f"{base}/emg-calibrations",
            f'{{"channel_count": 2, "data": {{}}, "quality_score": {token}}}',
            "body.quality_score",
        ),
        (
            "PUT",
            f"{base}/limits/index",
            json.dumps(LIMITS_BODY).replace('"force_max_n": 15.0', f'"force_max_n": {token}'),
            "body.force_max_n",
        ),
        (
            "POST",
            f"{base}/finger-measurements",
            f'{{"finger": "index", "proximal_mm": {token}, "middle_mm": 30.0}}',
            "body.proximal_mm",
        ),
    ]
    for method, url, text, field in cases:
        doc = problem(raw(world, method, url, text), 422)
        assert field in fields(doc), (url, doc)
        assert doc["errors"][0]["type"] == "finite_number", doc


def test_non_finite_query_numbers_are_422(world, base):
    a = world.headers("admin")
    for value in ("nan", "inf", "-inf", "1e999"):
        r = world.client.get(f"{base}/sessions/1/telemetry", params={"from_s": value}, headers=a)
        assert "query.from_s" in fields(problem(r, 422))
        r = world.client.get(f"{base}/sessions/1/telemetry", params={"to_s": value}, headers=a)
        assert "query.to_s" in fields(problem(r, 422))


def test_an_emg_document_of_finite_numbers_is_stored(world, base):
    data = {"baseline": [1.5, 2, -3e-7], "big": 2**64, "nested": {"ok": [0.0, None, True]}}
    r = world.client.post(
        f"{base}/emg-calibrations",
        headers=world.headers("therapist"),
        json={"channel_count": 3, "data": data, "quality_score": 0.9},
    )
    assert r.status_code == 201, r.text
    assert r.json()["data"] == data


# --- 4. numbers are strict: no booleans, no numeric strings -----------------------------------


def test_a_boolean_or_a_string_is_not_a_number(world, base):
    t = world.headers("therapist")
    meas = {"finger": "index", "proximal_mm": 50.0, "middle_mm": 30.0}
    for bad in (True, False, "30.0", "30", None):
        r = world.client.post(
            f"{base}/finger-measurements", headers=t, json={**meas, "middle_mm": bad}
        )
        assert fields(problem(r, 422)) == ["body.middle_mm"], bad
    for body, field in [
        ({**LIMITS_BODY, "force_max_n": True}, "body.force_max_n"),
        ({**LIMITS_BODY, "stroke_max_mm": "45"}, "body.stroke_max_mm"),
    ]:
        r = world.client.put(f"{base}/limits/index", headers=t, json=body)
        assert field in fields(problem(r, 422))
    for protocol, field in [
        ({**ramp_protocol(), "repetitions": True}, "body.protocol.repetitions"),
        ({**ramp_protocol(), "repetitions": 5.5}, "body.protocol.repetitions"),
        ({**ramp_protocol(), "sets": "2"}, "body.protocol.sets"),
        ({**MIRRORED, "gain": True}, "body.protocol.gain"),
        ({**MIRRORED, "emg_calibration_id": True}, "body.protocol.emg_calibration_id"),
    ]:
        r = world.client.post(
            f"{base}/prescriptions/validate", headers=t, json={"protocol": protocol}
        )
        assert field in fields(problem(r, 422)), protocol
    r = world.client.post(
        f"{base}/emg-calibrations",
        headers=t,
        json={"channel_count": True, "data": {}, "quality_score": 0.9},
    )
    assert fields(problem(r, 422)) == ["body.channel_count"]
    r = world.client.put(f"{base}/account", headers=world.headers("admin"), json={"user_id": True})
    assert fields(problem(r, 422)) == ["body.user_id"]


def test_booleans_and_timestamps_are_strict_too(world, base):
    a, t = world.headers("admin"), world.headers("therapist")
    r = world.client.patch(
        f"/api/v1/users/{world.users['other_therapist'].id}", headers=a, json={"is_active": 0}
    )
    assert fields(problem(r, 422)) == ["body.is_active"]
    r = world.client.patch("/api/v1/devices/1", headers=a, json={"is_active": "yes"})
    assert "body.is_active" in fields(problem(r, 422))
    meas = {"finger": "index", "proximal_mm": 50.0, "middle_mm": 30.0}
    for bad in (0, 1700000000, 1.5, True):
        r = world.client.post(
            f"{base}/finger-measurements", headers=t, json={**meas, "measured_at": bad}
        )
        assert fields(problem(r, 422)) == ["body.measured_at"], bad
    r = world.client.post(
        f"{base}/finger-measurements",
        headers=t,
        json={**meas, "measured_at": "2026-01-02T03:04:05+01:00"},
    )
    assert r.status_code == 201 and r.json()["measured_at"].startswith("2026-01-02T02:04:05")


def test_an_integral_float_is_an_integer(world, base):
    """JSON Schema's integer includes 5.0; a fraction or a boolean is not one."""
    t = world.headers("therapist")
    r = world.client.post(
        f"{base}/prescriptions/validate",
        headers=t,
        json={"protocol": {**ramp_protocol(), "repetitions": 5.0, "sets": 2.0}},
    )
    assert r.status_code == 200, r.text
    r = world.client.post(
        f"{base}/emg-calibrations",
        headers=t,
        json={"channel_count": 4.0, "data": {}, "quality_score": 0.9},
    )
    assert r.status_code == 201 and r.json()["channel_count"] == 4


def test_every_request_model_is_strict_about_numbers_and_booleans():
    """A guard for models added later: no int, float or bool field of any request model
    (app.schemas.common.In, the protocol documents) is lax."""
    import app.schemas.calibration_runs
    import app.schemas.devices
    import app.schemas.live  # noqa: F401
    import app.schemas.patients
    import app.schemas.protocols
    import app.schemas.sessions  # noqa: F401
    import app.schemas.users  # noqa: F401
    from app.protocols.params import _Doc
    from app.schemas.common import In

    models, stack = set(), [In, _Doc]
    while stack:
        for sub in stack.pop().__subclasses__():
            models.add(sub)
            stack.append(sub)
    assert len(models) > 30
    for model in models:
        nodes = [model.__pydantic_core_schema__]
        while nodes:
            node = nodes.pop()
            if isinstance(node, dict):
                if node.get("type") in ("int", "float", "bool"):
                    assert node.get("strict"), (model.__name__, node)
                nodes.extend(node.values())
            elif isinstance(node, list):
                nodes.extend(node)


def test_a_405_lists_every_method_of_the_path(world, base):
    r = world.client.request("OPTIONS", "/api/v1/users", headers=world.headers("admin"))
    assert problem(r, 405) and r.headers["allow"] == "GET, POST"
    r = world.client.put(f"{base}/prescriptions/validate", headers=world.headers("admin"), json={})
    assert problem(r, 405) and r.headers["allow"] == "POST"


def test_an_integer_is_a_number_where_a_float_is_expected(world, base):
    r = world.client.post(
        f"{base}/finger-measurements",
        headers=world.headers("therapist"),
        json={"finger": "index", "proximal_mm": 50, "middle_mm": 30},
    )
    assert r.status_code == 201, r.text
    assert (r.json()["proximal_mm"], r.json()["middle_mm"]) == (50.0, 30.0)
    protocol = {**ramp_protocol(10, 40), "rest_between_sets_s": 10}
    r = world.client.post(
        f"{base}/prescriptions/validate",
        headers=world.headers("therapist"),
        json={"protocol": protocol},
    )
    assert r.status_code == 200, r.text


# --- 5. bodies over the configured size ---------------------------------------------------------


def _big_emg(n_bytes: int) -> bytes:
    pad = "x" * n_bytes
    return json.dumps({"channel_count": 8, "data": {"pad": pad}, "quality_score": 0.9}).encode()


def test_a_10_mb_body_is_413_before_it_is_read(world, base):
    limit = world.app.state.settings.max_body_bytes
    r = world.client.post(
        f"{base}/emg-calibrations",
        content=_big_emg(10_000_000),
        headers={**world.headers("therapist"), "content-type": "application/json"},
    )
    doc = problem(r, 413)
    assert doc["type"] == "urn:exohand:problem:too-large"
    assert str(limit) in doc["detail"]
    with world.db() as db:  # nothing of it was stored
        assert all(len(json.dumps(c.data)) < limit for c in db.query(EmgCalibration))


def test_a_chunked_body_without_content_length_is_413_too(world, base):
    body = _big_emg(3 * 1024 * 1024)

    def chunks():
        for i in range(0, len(body), 65536):
            yield body[i : i + 65536]

    r = world.client.post(
        f"{base}/emg-calibrations",
        content=chunks(),
        headers={**world.headers("therapist"), "content-type": "application/json"},
    )
    assert "content-length" not in {k.lower() for k in r.request.headers}
    problem(r, 413)


def test_a_body_just_under_the_limit_is_read(world, base):
    limit = world.app.state.settings.max_body_bytes
    body = _big_emg(limit - 200)
    assert len(body) <= limit
    r = world.client.post(
        f"{base}/emg-calibrations",
        content=body,
        headers={**world.headers("therapist"), "content-type": "application/json"},
    )
    assert r.status_code == 201, r.text[:200]


def test_a_real_server_cuts_a_chunked_upload_off_at_the_limit(served, base):
    """Through uvicorn on a socket: a body streamed in 64 KiB chunks with no length is
    answered 413 without the server reading all 20 MiB of it."""
    sent = 0

    def chunks():
        nonlocal sent
        for _ in range(320):  # 20 MiB of JSON whitespace
            sent += 65536
            yield b" " * 65536

    with served.client(served.token) as c:
        r = c.post(
            f"{base}/emg-calibrations",
            content=chunks(),
            headers={"content-type": "application/json"},
        )
        assert "content-length" not in {k.lower() for k in r.request.headers}
        problem(r, 413)
    assert sent < 20 * 1024 * 1024


def test_a_deeply_nested_body_is_a_4xx_problem(world, base):
    deep = '{"channel_count": 2, "quality_score": 0.9, "data": {"a": ' + "[" * 100_000
    deep += "]" * 100_000 + "}}"
    r = raw(world, "POST", f"{base}/emg-calibrations", deep, who="therapist")
    assert 400 <= r.status_code < 500, r.text[:200]
    assert r.headers["content-type"] == PROBLEM


# --- 6. the linkage pose query ------------------------------------------------------------------

ABSURD = ["1e308", "-1", "nan", "inf", "-inf", "1e400", "0", "-0", "1e-320", "149.999"]


@pytest.mark.parametrize("param", ["proximal_mm", "middle_mm", "stroke_mm", "q_B_deg", "c2_mm"])
@pytest.mark.parametrize("pose", ["extension", "readings", "calibration"])
def test_absurd_linkage_queries_are_422_naming_the_parameter(world, pose, param):
    a = world.headers("therapist")
    for value in ABSURD:
        params = {"pose": pose, param: value}
        if pose == "readings":
            params = {"stroke_mm": "20", "q_B_deg": "30", **params}
        t0 = time.monotonic()
        r = world.client.get("/api/v1/linkage/index", params=params, headers=a)
        assert time.monotonic() - t0 < 5.0, params
        if r.status_code == 200:  # a value the linkage takes: a drawing of finite points
            pts = r.json()["points"]
            assert all(abs(x) < 1e4 and abs(y) < 1e4 for x, y in pts.values()), params
            continue
        doc = problem(r, 422)
        assert doc["errors"][0]["loc"][0] == "query", params
        if param in ("proximal_mm", "middle_mm") or value in ("nan", "inf", "-inf", "1e400"):
            assert f"query.{param}" in fields(doc), (params, doc)


def test_phalanx_lengths_the_linkage_cannot_fit_are_422_not_500(world):
    a = world.headers("therapist")
    for params, field in [
        ({"pose": "extension", "proximal_mm": "1"}, "query.proximal_mm"),
        ({"pose": "extension", "proximal_mm": "150"}, "query.proximal_mm"),
        ({"pose": "extension", "proximal_mm": "1e-9", "middle_mm": "150"}, "query.proximal_mm"),
        ({"pose": "calibration", "proximal_mm": "1"}, "query.proximal_mm"),
    ]:
        r = world.client.get("/api/v1/linkage/index", params=params, headers=a)
        assert fields(problem(r, 422)) == [field], params


# --- 7. malformed live-stream messages ----------------------------------------------------------


def _closed(ws) -> dict[str, Any]:
    """The next message of the server, which must be the close frame."""
    msg = ws.receive()
    assert msg["type"] == "websocket.close", msg
    return msg


@pytest.mark.parametrize(
    ("first", "code"),
    [
        ("[" * 100_000 + "]" * 100_000, 1009),  # RecursionError in json, and too big
        (json.dumps({"token": "x" * 100_000}), 1009),
        ("[" * 3000, 1008),  # small but nested past the parser's limit
        ("[" * 2000 + "]" * 2000, 1008),
        ("not json", 1008),
        ('{"token": 1}', 1008),
    ],
)
def test_a_malformed_first_stream_message_closes_with_a_reason(world, first, code):
    url = f"/api/v1/patients/{world.patient_id}/sessions/1/stream"
    with world.client.websocket_connect(url) as ws:
        ws.send_text(first)
        msg = _closed(ws)
    assert msg["code"] == code and msg.get("reason"), msg


def test_a_binary_first_stream_message_closes_with_1008(world):
    url = f"/api/v1/patients/{world.patient_id}/sessions/1/stream"
    with world.client.websocket_connect(url) as ws:
        ws.send_bytes(json.dumps({"token": world.tokens["therapist"]}).encode())
        assert _closed(ws)["code"] == 1008


@pytest.mark.parametrize("ident", [0, 2**31, 2**63])
def test_stream_ids_out_of_range_close_the_socket_not_a_500(world, ident):
    from starlette.websockets import WebSocketDisconnect

    for url in (
        f"/api/v1/patients/{world.patient_id}/sessions/{ident}/stream",
        f"/api/v1/patients/{ident}/sessions/1/stream",
    ):
        with (
            pytest.raises(WebSocketDisconnect) as closed,
            world.client.websocket_connect(url) as ws,
        ):
            ws.send_json({"token": world.tokens["therapist"]})
            ws.receive_json()
        assert closed.value.code == 1008


def _recv_until_closed(ws, timeout_s: float = 15.0) -> list[dict[str, Any]]:
    """Every message until the server closes the socket (fails after ``timeout_s``)."""
    msgs = []
    deadline = time.monotonic() + timeout_s
    try:
        while time.monotonic() < deadline:
            msgs.append(json.loads(ws.recv(timeout=deadline - time.monotonic())))
    except ConnectionClosed:
        return msgs
    pytest.fail(f"the stream did not close within {timeout_s} s")


def test_malformed_messages_on_a_live_stream_are_ignored_or_refused(served, matrix_world):
    """After the hello: deep, binary and non-JSON messages are ignored (an e-stop sent after
    them is still read and answered); a message over 4 KiB closes the stream with 1009 (the
    session goes on)."""
    w = World(
        client=matrix_world.client, app=served.app, patient_id=matrix_world.patient_id
    )  # sessions run in the served app
    sid, sid2 = live_session(w, SessionState.RUNNING), live_session(w, SessionState.RUNNING)
    token = matrix_world.tokens["therapist"]
    try:
        with connect(served.ws_url(w.patient_id, sid), open_timeout=10.0) as ws:
            ws.send(json.dumps({"token": token}))
            assert json.loads(ws.recv(timeout=10.0))["type"] == "hello"
            for junk in ("[" * 3000, "[" * 2000 + "]" * 2000, "{not json", b"\x00\x01", "[]"):
                ws.send(junk)
            ws.send(json.dumps({"type": "estop"}))
            msgs = _recv_until_closed(ws)  # the e-stop ends the session, and the stream
        with w.db() as db:
            ended = db.get(TherapySession, sid)
            why = (ended.state, ended.abort_reason)
        assert {"type": "estop_result", "device_acknowledged": True, "error": None} in msgs, why
        with connect(served.ws_url(w.patient_id, sid2), open_timeout=10.0) as ws:
            ws.send(json.dumps({"token": token}))
            assert json.loads(ws.recv(timeout=10.0))["type"] == "hello"
            ws.send("[" * 100_000 + "]" * 100_000)
            _recv_until_closed(ws)
            assert ws.protocol.close_rcvd is not None
            assert ws.protocol.close_rcvd.code == 1009 and ws.protocol.close_rcvd.reason
        assert served.app.state.sessions.runner(sid2) is not None  # the session goes on
    finally:
        end_live_session(w, sid)
        end_live_session(w, sid2)
