"""The OpenAPI document models every request and response, errors included."""

from __future__ import annotations

from app.db.enums import Finger
from app.main import create_app
from device.contract import FINGER_IDS


def test_every_operation_models_its_body_success_and_problem_responses():
    spec = create_app().openapi()
    problems = []
    for path, ops in spec["paths"].items():
        for method, op in ops.items():
            where = f"{method.upper()} {path}"
            ok = [c for c in op["responses"] if c.startswith("2")]
            if ok != ["204"]:
                for code in ok:
                    (media,) = op["responses"][code]["content"].values()  # JSON, PDF, CSV...
                    schema = media["schema"]
                    if not schema:
                        problems.append(f"{where}: response {code} has no schema")
            if "requestBody" in op:
                body = op["requestBody"]["content"]["application/json"]["schema"]
                if "$ref" not in body:
                    problems.append(f"{where}: request body is not a named model")
            if path == "/api/v1/health":
                expected: tuple[str, ...] = ()
            elif path.startswith("/api/v1/auth/"):
                expected = ("401", "422", "503")
            else:
                expected = ("401", "403", "404", "409", "422", "503")
            for code in expected:
                resp = op["responses"].get(code)
                if resp is None:
                    problems.append(f"{where}: no {code} response")
                    continue
                ref = resp["content"]["application/problem+json"]["schema"].get("$ref", "")
                if not ref.endswith("/Problem"):
                    problems.append(f"{where}: {code} is not a problem document")
    assert problems == []
    props = spec["components"]["schemas"]["Problem"]["properties"]
    assert {"type", "title", "status", "detail", "errors"} <= set(props)


def test_no_response_model_exposes_a_password_hash():
    spec = create_app().openapi()
    for name, schema in spec["components"]["schemas"].items():
        assert "password_hash" not in schema.get("properties", {}), name


def test_the_service_finger_names_are_the_device_contract_ones():
    assert tuple(f.value for f in Finger) == FINGER_IDS
