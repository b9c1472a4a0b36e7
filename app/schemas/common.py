"""Shared pieces of the API models."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Annotated

from pydantic import AfterValidator, AwareDatetime, BaseModel, ConfigDict, Field, Strict

DB_ID_MAX = 2**31 - 1
"""Largest row id (and offset) the API accepts: PostgreSQL's INTEGER is 32-bit."""


class Out(BaseModel):
    """Base of response models read from ORM objects."""

    model_config = ConfigDict(from_attributes=True)


class In(BaseModel):
    """Base of request models: unknown fields are refused, not silently dropped."""

    model_config = ConfigDict(extra="forbid")


Email = Annotated[
    str,
    Field(
        min_length=3,
        max_length=254,
        pattern=r"^[^@\s]+@[^@\s]+$",
        description="login name; compared case-insensitively",
    ),
]
Text = Annotated[str, Field(max_length=10_000)]

# Numbers of request documents are strict: a JSON number, never a boolean or a string
# (``true`` is not 1.0 mm); an integer is a number where a float is expected. Floats are
# finite (the request check of ``app/api/request_check.py`` refuses NaN and Infinity in
# any JSON document already; this keeps the models themselves honest).
Number = Annotated[float, Strict(), Field(allow_inf_nan=False)]
"""A finite JSON number (an integer is accepted), never a boolean or a numeric string."""
Integer = Annotated[int, Strict()]
"""A JSON integer, never a boolean, a float or a numeric string."""
DbId = Annotated[Integer, Field(ge=1, le=DB_ID_MAX)]
"""A reference to a row: 1 .. 2**31 - 1 (the range of the INTEGER id columns)."""
Name = Annotated[str, Field(min_length=1, max_length=200)]


def _to_utc(value: datetime) -> datetime:
    return value.astimezone(UTC)


UtcDatetime = Annotated[AwareDatetime, AfterValidator(_to_utc)]
"""A timestamp with an explicit offset, normalised to UTC."""
