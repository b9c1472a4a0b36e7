"""Emergency stop of a device, whatever it is doing (a session, a calibration, idle)."""

from __future__ import annotations

import asyncio
from typing import Annotated

from fastapi import APIRouter, Path, Request
from pydantic import BaseModel, Field

from app.api.deps import Credentials
from app.api.estop import await_ack, principal_of, record_estop
from app.api.problems import forbidden, not_found
from app.db.models import Device
from app.schemas.common import DB_ID_MAX

router = APIRouter(prefix="/devices", tags=["devices"])
DeviceId = Annotated[int, Path(ge=1, le=DB_ID_MAX)]


class DeviceEstopOut(BaseModel):
    """What the device emergency stop did."""

    device_id: int
    connected: bool = Field(description="false: the service holds no link to it (nothing moves)")
    device_acknowledged: bool
    error: str | None
    session_id: int | None = Field(description="the live session it aborted, if any")
    calibration_run_id: int | None = Field(description="the calibration it ended, if any")


def _device_exists(request: Request, device_id: int) -> bool:
    with request.app.state.record_factory() as db:
        return db.get(Device, device_id) is not None


@router.post("/{device_id}/estop", response_model=DeviceEstopOut)
async def estop_device(
    device_id: DeviceId,
    request: Request,
    credentials: Credentials,
) -> DeviceEstopOut:
    """Every finger of the device to its safe state at once (latched until the next start
    or calibration clears it); a session on it is aborted, a calibration on it ended. Staff
    only. The device is told before anything touches the database, and it works while the
    database is unavailable for a device this service holds a link to (docs/safety.md,
    "Emergency stop path")."""
    principal = await principal_of(request, credentials)
    if not principal.is_staff:
        raise forbidden("therapists and administrators only")
    connected, answer, error, sid = request.app.state.sessions.estop_device(
        device_id, principal.user_id, principal.who
    )
    if not connected and not await asyncio.to_thread(_device_exists, request, device_id):
        raise not_found("device", device_id)
    acked = False
    if answer is not None:
        acked, error = await await_ack(answer)
    run_id = await asyncio.to_thread(request.app.state.calibration_runs.end_on_device, device_id)
    client = request.client.host if request.client else None
    await record_estop(request.app, principal, client, "device", device_id, None,
                       {"device_acknowledged": acked, "session_id": sid,
                        "calibration_run_id": run_id})  # fmt: skip
    return DeviceEstopOut(
        device_id=device_id, connected=connected, device_acknowledged=acked, error=error,
        session_id=sid, calibration_run_id=run_id,
    )  # fmt: skip
