"""Protocol templates and prescriptions."""

from __future__ import annotations

from datetime import datetime

from pydantic import Field, TypeAdapter

from app.api.problems import FieldError
from app.db.enums import PrescriptionStatus, ProtocolKind
from app.protocols.params import Protocol, ProtocolDoc
from app.schemas.common import DbId, In, Name, Out, Text

protocol_adapter: TypeAdapter[ProtocolDoc] = TypeAdapter(Protocol)


class TemplateCreate(In):
    name: Name
    description: Text = ""
    protocol: Protocol


class TemplateUpdate(In):
    name: Name | None = None
    description: Text | None = None
    protocol: Protocol | None = None


class TemplateOut(Out):
    id: int
    name: str
    kind: ProtocolKind
    description: str
    protocol: Protocol = Field(validation_alias="params")
    created_by_id: int | None
    created_at: datetime
    updated_at: datetime


class PrescriptionCreate(In):
    """A prescription; ``protocol`` may be omitted to copy the template's."""

    name: Name
    template_id: DbId | None = None
    protocol: Protocol | None = None
    notes: Text = ""


class PrescriptionUpdate(In):
    name: Name | None = None
    protocol: Protocol | None = None
    status: PrescriptionStatus | None = None
    notes: Text | None = None


class ProtocolCheck(In):
    protocol: Protocol


class ProtocolCheckOut(Out):
    """Result of a dry-run check: ``valid`` is true when ``errors`` is empty."""

    valid: bool
    errors: list[FieldError] = Field(default_factory=list)


class PrescriptionOut(Out):
    id: int
    patient_id: int
    template_id: int | None
    name: str
    kind: ProtocolKind
    protocol: Protocol = Field(validation_alias="params")
    status: PrescriptionStatus
    notes: str
    prescribed_by_id: int | None
    created_at: datetime
    updated_at: datetime
