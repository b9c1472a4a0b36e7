"""The suite checks the schema (issue 11): schemathesis fuzzes every operation of the
OpenAPI document against the service on SQLite and on PostgreSQL, as an administrator and
as a therapist, and fails on any 5xx, a status code the document does not list, a wrong
content type or response headers, a response body that does not match its schema, a
schema-valid request refused by the request validation, or a schema-violating one accepted.

Each backend's service runs in uvicorn on a loopback port with accounts of its own (real
HTTP; no lifespan shared with other modules). A schema-valid case is sent to both services
with both tokens; a schema-violating one, refused before any query, to one of the four in
turn (``_targets``): the requests, not the generation, are the cost.
Examples are bounded (``MAX_EXAMPLES`` per operation in the fuzzing phase, plus the
schema's examples and the coverage phase's boundary cases): about 2-3 minutes here.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator
from contextlib import ExitStack, suppress
from dataclasses import dataclass
from typing import Any, get_args

import httpx
import pytest
import schemathesis
from fastapi import FastAPI
from hypothesis import HealthCheck, settings
from pydantic_core.core_schema import ErrorType
from schemathesis.config import SchemathesisConfig
from schemathesis.core.parameters import ParameterLocation

from app.api.routes import api_router
from app.db.enums import Role
from app.db.models import Patient, PatientTherapist, User
from app.main import create_app
from tests.app.conftest import settings_for
from tests.app.live_server import ServerThread

MAX_EXAMPLES = 10  # generated cases per operation in the fuzzing phase

# Operations that cannot be fuzzed safely against a shared in-process service:
EXCLUDED = [
    # revokes the very token the test calls with (every later case would be 401)
    ("POST", "/api/v1/auth/logout"),
    # starts a live session: connects the device, moves fingers, runs a runner thread
    ("POST", "/api/v1/patients/{patient_id}/sessions/{session_id}/start"),
    # leases a device and drives a finger to the calibration stroke, held until captured
    ("POST", "/api/v1/patients/{patient_id}/calibration-runs"),
]


ROLES = ("admin", "therapist")  # every case is sent with each role's token
PASSWORD = "fuzzing password 1"


@dataclass
class Service:
    """One service under test: uvicorn on loopback on one backend, with its accounts."""

    backend: str
    server: ServerThread
    tokens: dict[str, str]
    own_ids: frozenset[str]  # ids of the accounts the tokens belong to
    spare_id: int  # an account the fuzzer may edit in their place


def _start(backend: str, url: str, stack: ExitStack) -> Service:
    """A migrated service on ``url`` with an administrator, a therapist (assigned to one
    patient, so the therapist's cases reach patient data) and a spare therapist."""
    app = create_app(settings_for(url, warm_emulator=False))
    server = stack.enter_context(ServerThread(app))
    ids: dict[str, int] = {}
    with app.state.session_factory() as db:
        for key, role in (
            ("admin", Role.ADMIN),
            ("therapist", Role.THERAPIST),
            ("spare", Role.THERAPIST),
        ):
            user = User(
                email=f"{key}@fuzz.test",
                full_name=key,
                role=role,
                password_hash=app.state.hasher.hash(PASSWORD),
            )
            db.add(user)
            db.flush()
            ids[key] = user.id
        patient = Patient(identifier="FUZZ-1", affected_hand="right")
        db.add(patient)
        db.flush()
        db.add(PatientTherapist(patient_id=patient.id, therapist_id=ids["therapist"]))
        db.commit()
    tokens = {}
    for role in ROLES:
        r = httpx.post(
            f"{server.base}/api/v1/auth/login",
            json={"email": f"{role}@fuzz.test", "password": PASSWORD},
        )
        r.raise_for_status()
        tokens[role] = r.json()["access_token"]
    own = frozenset(str(ids[r]) for r in ROLES)
    return Service(backend, server, tokens, own, ids["spare"])


@pytest.fixture(scope="module")
def services(request: pytest.FixtureRequest) -> Iterator[list[Service]]:
    """The service on SQLite and on PostgreSQL at once: each generated case is sent to
    both (generation, not the requests, is the cost). Without a PostgreSQL server only the
    SQLite one runs (the skip reason is in the conftest fixture)."""
    urls = {"sqlite": request.getfixturevalue("sqlite_url")}
    with suppress(pytest.skip.Exception):
        urls["postgresql"] = request.getfixturevalue("postgres_url")
    with ExitStack() as stack:
        yield [_start(backend, url, stack) for backend, url in urls.items()]


def _openapi_document() -> dict[str, Any]:
    """The service's OpenAPI document, built at collection time without a database (the
    API router alone; ``test_the_document_fuzzed_is_the_service_s`` checks it is the one
    the service serves)."""
    app = FastAPI(title="exohand clinic service", version="0.1.0")
    app.include_router(api_router)
    return app.openapi()


schema = schemathesis.openapi.from_dict(
    _openapi_document(),
    config=SchemathesisConfig.from_dict(
        {
            # No NUL in generated strings: every route refuses them (422, naming the
            # field: app/api/request_check.py), a rule the document cannot state per field.
            "generation": {"max-examples": MAX_EXAMPLES, "allow-x00": False},
            # A schema-valid request may still break one of the service's own rules (422);
            # schema_valid_input_passes_request_validation below tells them apart.
            "checks": {
                "positive_data_acceptance": {
                    "expected-statuses": ["2xx", "3xx", "401", "403", "404", "409", "422"]
                }
            },
        }
    ),
)
for _method, _path in EXCLUDED:
    schema = schema.exclude(method=_method, path=_path)


def test_the_document_fuzzed_is_the_service_s(services: list[Service]):
    built = _openapi_document()
    for service in services:
        served = httpx.get(f"{service.server.base}/openapi.json").json()
        assert served["paths"] == built["paths"], service.backend
        assert served["components"] == built["components"], service.backend


# Error types of the request validation itself (pydantic's, and app/api/request_check.py's).
# A request the document allows must never fail them; a 422 of the service's own rules
# (a patient's limits, an id that names no row, a wrong password, cross-field order
# checks, which raise pydantic's value_error) is an answer the document cannot foresee.
VALIDATION_TYPES = (frozenset(get_args(ErrorType)) - {"value_error", "assertion_error"}) | {
    "string_nul",
    "string_unicode",
    "finite_number",
}


def schema_valid_input_passes_request_validation(ctx, response, case) -> bool | None:
    """A schema-valid case (positive mode) answered 422 fails if any of its errors is a
    request-validation error: then the document allows what the models refuse."""
    meta = case.meta
    if meta is None or not meta.generation.mode.is_positive or response.status_code != 422:
        return None
    errors = response.json().get("errors", [])
    refused = [e for e in errors if e.get("type") in VALIDATION_TYPES]
    assert not refused, f"a request the document allows was refused by validation: {refused}"
    return None


_turn = itertools.count()


def _targets(case, services: list[Service]) -> list[tuple[Service, str]]:
    """Where ``case`` is sent. A schema-valid case reaches the handlers and the database:
    every backend with every role. A negative case is refused by the request validation
    before any query (the same on both backends; the role decides only 401/403 first), so
    each goes to one (backend, role) pair in turn: the coverage phase's hundreds of
    negative cases per operation would otherwise quadruple the run."""
    pairs = [(service, role) for service in services for role in ROLES]
    meta = case.meta
    if meta is None or meta.generation.mode.is_positive:
        return pairs
    return [pairs[next(_turn) % len(pairs)]]


@schema.parametrize()
@settings(
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
def test_the_service_answers_as_its_openapi_document_says(case, services):
    user_id = case.path_parameters.get("user_id") if case.path_parameters else None
    # A case made invalid in its headers is one without (valid) credentials: the token is
    # not added back, or the request would be a valid one the check expects refused.
    unauthenticated = case.meta is not None and case.meta.is_negative_at(ParameterLocation.HEADER)
    for service, role in _targets(case, services):
        if str(user_id) in service.own_ids:
            # An administrator's PATCH /users/{id} may deactivate or demote the account
            # this test calls with: such ids go to the spare account.
            case.path_parameters["user_id"] = service.spare_id
        elif user_id is not None:
            case.path_parameters["user_id"] = user_id
        case.call_and_validate(
            base_url=service.server.base,
            headers=None
            if unauthenticated
            else {"Authorization": f"Bearer {service.tokens[role]}"},
            additional_checks=[schema_valid_input_passes_request_validation],
        )
