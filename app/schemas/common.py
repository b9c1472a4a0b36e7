"""Shared pieces of the API models."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Annotated, Any

from pydantic import (
    AfterValidator,
    AwareDatetime,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    Strict,
)
from pydantic_core import PydanticCustomError

DB_ID_MAX = 2**31 - 1
"""Largest row id (and offset) the API accepts: PostgreSQL's INTEGER is 32-bit."""


class Out(BaseModel):
    """Base of response models read from ORM objects."""

    model_config = ConfigDict(from_attributes=True)


class In(BaseModel):
    """Base of request models: unknown fields are refused, not silently dropped."""

    model_config = ConfigDict(extra="forbid")


# Whitespace spelled out: ``\s`` means other characters in ECMA-262 (the OpenAPI document's
# regex dialect: no U+001C-U+001F or U+0085, but U+FEFF) than in Python and Rust (pydantic);
# this class is every character either calls whitespace, the same in all three.
_NO_SPACE_OR_AT = (
    r"[^@\t\n\v\f\r \x1c-\x1f\x85\xa0\u1680\u2000-\u200a\u2028\u2029\u202f\u205f\u3000\ufeff]"
)
Email = Annotated[
    str,
    Field(
        min_length=3,
        max_length=254,
        pattern=rf"^{_NO_SPACE_OR_AT}+@{_NO_SPACE_OR_AT}+$",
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


def as_integer(value: Any) -> Any:
    """An integral float (``5.0``, a JSON Schema integer) as the int it is; anything else
    is left to the strict int check (which refuses booleans, strings and ``5.5``)."""
    if isinstance(value, float) and value.is_integer():
        return int(value)
    return value


Integer = Annotated[int, BeforeValidator(as_integer), Strict()]
"""A JSON integer (``5`` or ``5.0``), never a boolean, a fraction or a numeric string."""
Boolean = Annotated[bool, Strict()]
"""A JSON boolean, never 0 / 1 or a string such as "yes"."""
# (bounds before the before-validator, in one Annotated: nested, they leave the JSON schema)
DbId = Annotated[int, Strict(), Field(ge=1, le=DB_ID_MAX), BeforeValidator(as_integer)]
"""A reference to a row: 1 .. 2**31 - 1 (the range of the INTEGER id columns)."""
Name = Annotated[str, Field(min_length=1, max_length=200)]


def _to_utc(value: datetime) -> datetime:
    return value.astimezone(UTC)


def _not_a_number(value: Any) -> Any:
    """Refuse a number (or boolean) where a timestamp is expected: pydantic would read
    ``0`` as 1970-01-01; the API takes ISO 8601 text only."""
    if isinstance(value, int | float):
        raise PydanticCustomError("datetime_type", "Input should be an ISO 8601 date-time string")
    return value


UtcDatetime = Annotated[AwareDatetime, BeforeValidator(_not_a_number), AfterValidator(_to_utc)]
"""A timestamp with an explicit offset, normalised to UTC."""
