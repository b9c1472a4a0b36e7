"""Accounts and login."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated

from pydantic import Field, field_validator

from app.db.enums import Role
from app.schemas.common import Boolean, Email, In, Name, Out

Password = Annotated[str, Field(min_length=10, max_length=200)]


class UserCreate(In):
    email: Email
    full_name: Name
    role: Role
    password: Password

    @field_validator("email")
    @classmethod
    def _lower(cls, v: str) -> str:
        return v.lower()


class UserUpdate(In):
    full_name: Name | None = None
    role: Role | None = None
    is_active: Boolean | None = None
    password: Password | None = Field(None, description="reset the password")


class UserOut(Out):
    id: int
    email: str
    full_name: str
    role: Role
    is_active: bool
    created_at: datetime
    last_login_at: datetime | None


class LoginRequest(In):
    email: Email
    password: Annotated[str, Field(min_length=1, max_length=200)]


class TokenOut(Out):
    access_token: str
    token_type: str = "bearer"
    expires_at: datetime
    user: UserOut


class PasswordChange(In):
    current_password: Annotated[str, Field(min_length=1, max_length=200)]
    new_password: Password
