"""The patient links of list-read audit entries are append-only in the database too."""

from __future__ import annotations

import pytest
from sqlalchemy import text
from sqlalchemy.exc import DBAPIError

from app.db import migrate
from app.db.session import make_engine


@pytest.fixture(params=["sqlite", "postgresql"])
def migrated_url(request: pytest.FixtureRequest, tmp_path):
    url = (
        f"sqlite:///{tmp_path / 'links.db'}"
        if request.param == "sqlite"
        else request.getfixturevalue("postgres_url")
    )
    migrate.upgrade(url)
    yield url
    migrate.downgrade(url, "base")


def test_audit_event_patient_links_refuse_update_and_delete(migrated_url: str):
    engine = make_engine(migrated_url)
    try:
        with engine.begin() as conn:
            conn.execute(
                text(
                    "INSERT INTO patients (identifier, affected_hand, diagnosis, notes, "
                    "created_at, updated_at) VALUES ('L-1', 'left', '', '', CURRENT_TIMESTAMP, "
                    "CURRENT_TIMESTAMP)"
                )
            )
            conn.execute(
                text(
                    "INSERT INTO audit_events (occurred_at, action, resource_type, detail) "
                    "VALUES (CURRENT_TIMESTAMP, 'read', 'patient', '{}')"
                )
            )
            conn.execute(
                text(
                    "INSERT INTO audit_event_patients (audit_event_id, patient_id) "
                    "SELECT (SELECT max(id) FROM audit_events), (SELECT max(id) FROM patients)"
                )
            )
        for statement in (
            "UPDATE audit_event_patients SET patient_id = patient_id + 1",
            "DELETE FROM audit_event_patients",
        ):
            with pytest.raises(DBAPIError, match="append-only"), engine.begin() as conn:
                conn.execute(text(statement))
        with engine.connect() as conn:
            assert conn.scalar(text("SELECT count(*) FROM audit_event_patients")) == 1
    finally:
        engine.dispose()
