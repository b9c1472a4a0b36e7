"""What the resource routers share: pages, lookups by id, audited reads, partial updates.

Each router still declares its own endpoints (paths, parameters, response models and the
role dependencies stay visible where they are used and complete in OpenAPI); these helpers
only do the repeated work inside them.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, TypeVar

from pydantic import BaseModel
from sqlalchemy import Select
from sqlalchemy.orm import Session

from app.api.deps import owned
from app.api.pagination import Page, PageParams, fetch_page
from app.api.problems import not_found
from app.auth import audit
from app.auth.audit import Caller
from app.db.enums import AuditAction
from app.db.models import Patient

M = TypeVar("M")
Out = TypeVar("Out", bound=BaseModel)


def page_of(out: type[Out], rows: Sequence[Any], total: int, page: PageParams) -> Page[Out]:
    """``rows`` validated as ``out``, as one :class:`Page`."""
    items = [out.model_validate(r) for r in rows]
    return Page(items=items, total=total, limit=page.limit, offset=page.offset)


def list_page(db: Session, stmt: Select[Any], page: PageParams, out: type[Out]) -> Page[Out]:
    """One page of ``stmt`` (ordered) as ``out`` (no audit: not patient data)."""
    rows, total = fetch_page(db, stmt, page)
    return page_of(out, rows, total, page)


def get_or_404(db: Session, model: type[M], ident: int, what: str) -> M:
    """Row ``ident`` of ``model`` or a 404 naming ``what``."""
    row = db.get(model, ident)
    if row is None:
        raise not_found(what, ident)
    return row


def patient_page(
    db: Session,
    caller: Caller,
    patient: Patient,
    stmt: Select[Any],
    page: PageParams,
    out: type[Out],
    resource_type: str,
) -> Page[Out]:
    """One page of a patient's records, audited as one READ naming the ids shown."""
    rows, total = fetch_page(db, stmt, page)
    audit.record(
        db,
        caller,
        AuditAction.READ,
        resource_type,
        None,
        patient.id,
        detail={"ids": [r.id for r in rows]},
    )
    db.commit()
    return page_of(out, rows, total, page)


def read_owned(
    db: Session,
    caller: Caller,
    patient: Patient,
    model: type[M],
    ident: int,
    what: str,
    resource_type: str,
) -> M:
    """Record ``ident`` of ``model`` belonging to ``patient`` (404 otherwise), its read
    audited and committed."""
    row = owned(db, model, ident, patient, what)
    audit.record(db, caller, AuditAction.READ, resource_type, ident, patient.id)
    db.commit()
    return row


def apply_changes(row: object, body: BaseModel, **dump: Any) -> list[str]:
    """Set on ``row`` every field ``body`` gives a non-null value; returns their names,
    sorted (what the UPDATE audit entry lists). ``dump`` goes to ``model_dump``."""
    changes = {
        k: v for k, v in body.model_dump(exclude_unset=True, **dump).items() if v is not None
    }
    for field, value in changes.items():
        setattr(row, field, value)
    return sorted(changes)
