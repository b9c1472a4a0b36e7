"""Protocol templates (staff only; not patient data)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path, Response
from sqlalchemy import select

from app.api.crud import get_or_404, list_page
from app.api.deps import Db, StaffCaller, flush
from app.api.pagination import Page, Paging
from app.auth import audit
from app.db.enums import AuditAction
from app.db.models import ProtocolTemplate
from app.schemas.common import DB_ID_MAX
from app.schemas.protocols import TemplateCreate, TemplateOut, TemplateUpdate

router = APIRouter(prefix="/protocol-templates", tags=["protocols"])
TemplateId = Annotated[int, Path(ge=1, le=DB_ID_MAX)]


def _template(db: Db, template_id: int) -> ProtocolTemplate:
    return get_or_404(db, ProtocolTemplate, template_id, "protocol template")


@router.get("", response_model=Page[TemplateOut])
def list_templates(caller: StaffCaller, db: Db, page: Paging) -> Page[TemplateOut]:
    stmt = select(ProtocolTemplate).order_by(ProtocolTemplate.name)
    return list_page(db, stmt, page, TemplateOut)


@router.post("", response_model=TemplateOut, status_code=201)
def create_template(body: TemplateCreate, caller: StaffCaller, db: Db) -> TemplateOut:
    tpl = ProtocolTemplate(
        name=body.name,
        description=body.description,
        kind=body.protocol.kind,
        params=body.protocol.model_dump(mode="json"),
        created_by_id=caller.id,
    )
    db.add(tpl)
    flush(db, f"a template named {body.name!r} exists")
    audit.record(db, caller, AuditAction.CREATE, "protocol_template", tpl.id)
    db.commit()
    return TemplateOut.model_validate(tpl)


@router.get("/{template_id}", response_model=TemplateOut)
def get_template(template_id: TemplateId, caller: StaffCaller, db: Db) -> TemplateOut:
    return TemplateOut.model_validate(_template(db, template_id))


@router.patch("/{template_id}", response_model=TemplateOut)
def update_template(
    template_id: TemplateId, body: TemplateUpdate, caller: StaffCaller, db: Db
) -> TemplateOut:
    tpl = _template(db, template_id)
    if body.name is not None:
        tpl.name = body.name
    if body.description is not None:
        tpl.description = body.description
    if body.protocol is not None:
        tpl.kind = body.protocol.kind
        tpl.params = body.protocol.model_dump(mode="json")
    flush(db, f"a template named {body.name!r} exists")
    audit.record(
        db,
        caller,
        AuditAction.UPDATE,
        "protocol_template",
        tpl.id,
        detail={"fields": sorted(body.model_dump(exclude_unset=True))},
    )
    db.commit()
    return TemplateOut.model_validate(tpl)


@router.delete("/{template_id}", status_code=204, response_class=Response)
def delete_template(template_id: TemplateId, caller: StaffCaller, db: Db) -> Response:
    """Delete a template; prescriptions made from it keep their own copy of the protocol."""
    tpl = _template(db, template_id)
    db.delete(tpl)
    audit.record(
        db, caller, AuditAction.DELETE, "protocol_template", template_id, detail={"name": tpl.name}
    )
    db.commit()
    return Response(status_code=204)
