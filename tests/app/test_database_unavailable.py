"""A request the database cannot serve now is a 503 problem document, and nothing is lost."""

from __future__ import annotations

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient
from sqlalchemy import Engine

from app.db.session import make_engine
from app.main import create_app
from tests.app.conftest import World, settings_for


def _one_connection_app(database_url: str) -> tuple[FastAPI, Engine]:
    """The service on an engine whose pool holds one connection (0.3 s checkout timeout)."""
    engine = make_engine(database_url, pool_size=1, max_overflow=0, pool_timeout=0.3)
    return create_app(settings_for(database_url), engine=engine), engine


def test_no_free_database_connection_is_a_503_to_retry_and_then_served(
    world: World, database_url: str
):
    app, engine = _one_connection_app(database_url)
    with TestClient(app) as client:
        token = world.tokens["therapist"]
        h = {"Authorization": f"Bearer {token}"}
        assert client.get("/api/v1/patients", headers=h).status_code == 200
        with engine.connect():  # the pool's only connection, held as by a stuck writer
            r = client.get("/api/v1/patients", headers=h)
            changed = client.patch(f"/api/v1/patients/{world.patient_id}",
                                   json={"notes": "written while the pool was empty"},
                                   headers=h)  # fmt: skip
        assert r.status_code == 503, r.text
        assert r.headers["content-type"] == "application/problem+json"
        assert r.headers["retry-after"] == "2"
        body = r.json()
        assert body["type"] == "urn:exohand:problem:database-unavailable"
        assert "overloaded" in body["detail"] and body["instance"] == "/api/v1/patients"
        assert changed.status_code == 503
        again = client.get(f"/api/v1/patients/{world.patient_id}", headers=h)
        assert again.status_code == 200
        assert again.json()["notes"] != "written while the pool was empty"


def test_an_unexpected_failure_is_a_500_problem_document_without_its_traceback(
    database_url: str,
):
    app = create_app(settings_for(database_url))

    def broken() -> None:
        raise RuntimeError("secret internals")

    app.add_api_route("/api/v1/broken-for-test", broken)
    with TestClient(app, raise_server_exceptions=False) as client:
        r = client.get("/api/v1/broken-for-test")
    assert r.status_code == 500
    assert r.headers["content-type"] == "application/problem+json"
    assert r.json()["title"] == "Internal server error"
    assert "secret" not in r.text


def test_the_live_stream_is_closed_try_again_later_when_the_database_is_unavailable(
    world: World, database_url: str
):
    from starlette.websockets import WebSocketDisconnect

    app, engine = _one_connection_app(database_url)
    url = f"/api/v1/patients/{world.patient_id}/sessions/1/stream"
    with TestClient(app) as client, engine.connect(), client.websocket_connect(url) as ws:
        ws.send_json({"token": world.tokens["therapist"]})
        with pytest.raises(WebSocketDisconnect) as closed:
            ws.receive_json()
    assert closed.value.code == 1013
