"""Exoskeleton units: administrators manage them, therapists read them."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path, Response
from sqlalchemy import select

from app.api.crud import apply_changes, get_or_404, list_page
from app.api.deps import AdminCaller, Db, StaffCaller, flush
from app.api.pagination import Page, Paging
from app.auth import audit
from app.db.enums import AuditAction
from app.db.models import Device
from app.schemas.common import DB_ID_MAX
from app.schemas.devices import DeviceCreate, DeviceOut, DeviceUpdate

router = APIRouter(prefix="/devices", tags=["devices"])
DeviceId = Annotated[int, Path(ge=1, le=DB_ID_MAX)]


@router.get("", response_model=Page[DeviceOut])
def list_devices(caller: StaffCaller, db: Db, page: Paging) -> Page[DeviceOut]:
    return list_page(db, select(Device).order_by(Device.id), page, DeviceOut)


@router.post("", response_model=DeviceOut, status_code=201)
def create_device(body: DeviceCreate, caller: AdminCaller, db: Db) -> DeviceOut:
    device = Device(**body.model_dump(mode="json"))
    db.add(device)
    flush(db, f"a device with serial {body.serial} exists")
    audit.record(db, caller, AuditAction.CREATE, "device", device.id)
    db.commit()
    return DeviceOut.model_validate(device)


@router.get("/{device_id}", response_model=DeviceOut)
def get_device(device_id: DeviceId, caller: StaffCaller, db: Db) -> DeviceOut:
    return DeviceOut.model_validate(get_or_404(db, Device, device_id, "device"))


@router.patch("/{device_id}", response_model=DeviceOut)
def update_device(
    device_id: DeviceId, body: DeviceUpdate, caller: AdminCaller, db: Db
) -> DeviceOut:
    device = get_or_404(db, Device, device_id, "device")
    fields = apply_changes(device, body, mode="json")
    audit.record(db, caller, AuditAction.UPDATE, "device", device.id, detail={"fields": fields})
    db.commit()
    return DeviceOut.model_validate(device)


@router.delete("/{device_id}", status_code=204, response_class=Response)
def delete_device(device_id: DeviceId, caller: AdminCaller, db: Db) -> Response:
    """Remove a device; past sessions and calibrations keep their records without it."""
    device = get_or_404(db, Device, device_id, "device")
    db.delete(device)
    audit.record(
        db, caller, AuditAction.DELETE, "device", device_id, detail={"serial": device.serial}
    )
    db.commit()
    return Response(status_code=204)
