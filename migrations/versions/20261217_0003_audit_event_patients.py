"""Audit entries link every patient they concern: a list read is one entry, not one per row.

``audit_event_patients`` is append-only like ``audit_events`` (triggers refuse UPDATE and
DELETE; on PostgreSQL also TRUNCATE). Entries written before this revision keep their one
``patient_id`` each and need no links.

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-17 09:15:00
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0003"
down_revision: str | None = "0002"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

TABLE = "audit_event_patients"
APPEND_ONLY_MESSAGE = f"{TABLE} is append-only"

SQLITE_TRIGGERS = [
    f"""CREATE TRIGGER {TABLE}_no_{op_name} BEFORE {op_name.upper()} ON {TABLE}
    BEGIN SELECT RAISE(ABORT, '{APPEND_ONLY_MESSAGE}'); END"""
    for op_name in ("update", "delete")
]
POSTGRES_TRIGGERS = [
    f"""CREATE FUNCTION {TABLE}_append_only() RETURNS trigger LANGUAGE plpgsql AS $$
    BEGIN RAISE EXCEPTION '{APPEND_ONLY_MESSAGE}'; END $$""",
    f"""CREATE TRIGGER {TABLE}_append_only BEFORE UPDATE OR DELETE ON {TABLE}
    FOR EACH ROW EXECUTE FUNCTION {TABLE}_append_only()""",
    f"""CREATE TRIGGER {TABLE}_no_truncate BEFORE TRUNCATE ON {TABLE}
    FOR EACH STATEMENT EXECUTE FUNCTION {TABLE}_append_only()""",
]


def upgrade() -> None:
    op.create_table(
        TABLE,
        sa.Column("audit_event_id", sa.Integer(), nullable=False),
        sa.Column("patient_id", sa.Integer(), nullable=False),
        sa.ForeignKeyConstraint(
            ["audit_event_id"],
            ["audit_events.id"],
            name=op.f("fk_audit_event_patients_audit_event_id_audit_events"),
            ondelete="RESTRICT",
        ),
        sa.ForeignKeyConstraint(
            ["patient_id"],
            ["patients.id"],
            name=op.f("fk_audit_event_patients_patient_id_patients"),
            ondelete="RESTRICT",
        ),
        sa.PrimaryKeyConstraint(
            "audit_event_id", "patient_id", name=op.f("pk_audit_event_patients")
        ),
    )
    with op.batch_alter_table(TABLE, schema=None) as batch_op:
        batch_op.create_index(
            batch_op.f("ix_audit_event_patients_patient_id"), ["patient_id"], unique=False
        )
    dialect = op.get_bind().dialect.name
    statements = {"sqlite": SQLITE_TRIGGERS, "postgresql": POSTGRES_TRIGGERS}.get(dialect)
    if statements is None:
        raise NotImplementedError(f"no append-only audit triggers for dialect {dialect!r}")
    for statement in statements:
        op.execute(statement)


def downgrade() -> None:
    if op.get_bind().dialect.name == "postgresql":
        op.execute(f"DROP TRIGGER {TABLE}_no_truncate ON {TABLE}")
        op.execute(f"DROP TRIGGER {TABLE}_append_only ON {TABLE}")
        op.execute(f"DROP FUNCTION {TABLE}_append_only()")
    # SQLite drops a table's triggers with the table.
    with op.batch_alter_table(TABLE, schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_audit_event_patients_patient_id"))
    op.drop_table(TABLE)
