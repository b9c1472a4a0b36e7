"""Exoskeleton units."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated

from pydantic import BeforeValidator, Field, Strict, field_validator

from app.db.enums import Finger
from app.schemas.common import Boolean, In, Out, Text, as_integer

Serial = Annotated[str, Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9._-]+$")]
ConnectionUrl = Annotated[
    str,
    Field(
        min_length=1,
        max_length=500,
        description="serial port (/dev/ttyUSB0), socket://host:port, or emulator://",
    ),
]
Baudrate = Annotated[int, Strict(), Field(ge=1200, le=4_000_000), BeforeValidator(as_integer)]


def _distinct_fingers(v: list[Finger] | None) -> list[Finger] | None:
    if v is not None and len(set(v)) != len(v):
        raise ValueError("fingers must be distinct")
    return v


class DeviceCreate(In):
    serial: Serial
    label: Annotated[str, Field(max_length=200)] = ""
    fingers_fitted: list[Finger] = Field(min_length=1, max_length=4)
    connection_url: ConnectionUrl
    baudrate: Baudrate = 115200
    notes: Text = ""

    _fingers = field_validator("fingers_fitted")(_distinct_fingers)


class DeviceUpdate(In):
    label: Annotated[str, Field(max_length=200)] | None = None
    fingers_fitted: list[Finger] | None = Field(None, min_length=1, max_length=4)
    connection_url: ConnectionUrl | None = None
    baudrate: Baudrate | None = None
    notes: Text | None = None
    is_active: Boolean | None = None

    _fingers = field_validator("fingers_fitted")(_distinct_fingers)


class DeviceOut(Out):
    id: int
    serial: str
    label: str
    fingers_fitted: list[Finger]
    connection_url: str
    baudrate: int
    notes: str
    is_active: bool
    created_at: datetime
    updated_at: datetime
