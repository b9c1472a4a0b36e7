"""Problem-detail errors (RFC 9457): every error response is ``application/problem+json``.

Members: ``type`` (a URN naming the problem), ``title``, ``status``, ``detail`` and, for
validation problems, ``errors``: one entry per offending field with its location.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Mapping, Sequence
from http import HTTPStatus
from typing import Any

from fastapi import FastAPI, Request, WebSocket
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel, Field
from sqlalchemy.exc import DBAPIError
from sqlalchemy.exc import TimeoutError as PoolTimeoutError
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import Match

from app.db.enums import Finger, ProtocolKind, Trajectory
from app.db.errors import is_transient

PROBLEM_MEDIA_TYPE = "application/problem+json"
PROBLEM_URN = "urn:exohand:problem:"
DATABASE_RETRY_AFTER_S = 2
WS_TRY_AGAIN_LATER = 1013  # WebSocket close codes (RFC 6455 registry)
WS_INTERNAL_ERROR = 1011

log = logging.getLogger(__name__)


class FieldError(BaseModel):
    """One invalid field: where it is, what is wrong, and a machine-readable code."""

    loc: list[str | int] = Field(description="path to the field, e.g. ['body', 'name']")
    field: str = Field(description="the same path joined with dots")
    message: str
    type: str = Field(description="error code, e.g. 'missing' or 'limits.stroke_max'")


class Problem(BaseModel):
    """An RFC 9457 problem document."""

    type: str = Field(default="about:blank", description="URN naming the problem type")
    title: str
    status: int
    detail: str | None = None
    instance: str | None = None
    errors: list[FieldError] = Field(default_factory=list)


def field_error(loc: Sequence[str | int], message: str, type_: str) -> FieldError:
    """Build a :class:`FieldError` from a location path."""
    path = [p if isinstance(p, int) else str(p) for p in loc]
    return FieldError(loc=path, field=".".join(str(p) for p in path), message=message, type=type_)


class ProblemError(Exception):
    """Raise to answer with a problem document."""

    def __init__(
        self,
        status: int,
        title: str,
        detail: str | None = None,
        slug: str | None = None,
        errors: Sequence[FieldError] = (),
        headers: dict[str, str] | None = None,
    ) -> None:
        super().__init__(detail or title)
        self.problem = Problem(
            type=PROBLEM_URN + slug if slug else "about:blank",
            title=title,
            status=status,
            detail=detail,
            errors=list(errors),
        )
        self.headers = headers


def not_found(what: str, ident: object) -> ProblemError:
    """404 for a resource that does not exist or that the caller may not see."""
    return ProblemError(404, "Not found", f"{what} {ident} not found", slug="not-found")


def forbidden(detail: str) -> ProblemError:
    return ProblemError(403, "Forbidden", detail, slug="forbidden")


def conflict(detail: str) -> ProblemError:
    return ProblemError(409, "Conflict", detail, slug="conflict")


def invalid(
    errors: Sequence[FieldError], detail: str = "the request has invalid fields"
) -> ProblemError:
    """422 listing the invalid fields."""
    return ProblemError(422, "Validation failed", detail, slug="validation", errors=errors)


def _response(
    problem: Problem, request: Request, headers: Mapping[str, str] | None
) -> JSONResponse:
    problem.instance = request.url.path
    return JSONResponse(
        problem.model_dump(mode="json"),
        status_code=problem.status,
        media_type=PROBLEM_MEDIA_TYPE,
        headers=headers,
    )


async def _problem_handler(request: Request, exc: ProblemError) -> JSONResponse:
    return _response(exc.problem.model_copy(), request, exc.headers)


async def _http_handler(request: Request, exc: StarletteHTTPException) -> JSONResponse:
    title = HTTPStatus(exc.status_code).phrase
    detail = exc.detail if isinstance(exc.detail, str) and exc.detail != title else None
    problem = Problem(title=title, status=exc.status_code, detail=detail)
    headers = exc.headers
    if exc.status_code == 405:  # Starlette names only the first route of the path's methods
        headers = {**(headers or {}), "Allow": ", ".join(_allowed_methods(request))}
    return _response(problem, request, headers)


_METHODS = ("GET", "HEAD", "POST", "PUT", "PATCH", "DELETE", "OPTIONS")


def _allowed_methods(request: Request) -> list[str]:
    """Every method some route of the application serves at the request's path (RFC 9110
    15.5.6: a 405 lists them all in ``Allow``), found by asking the routes (included
    routers resolve their own) whether they would serve each method there."""
    routes = request.app.router.routes
    return [
        method
        for method in _METHODS
        if any(r.matches({**request.scope, "method": method})[0] is Match.FULL for r in routes)
    ]


# Discriminator tags pydantic puts into error locations, keyed by the element before them;
# dropped so a field has one location whether pydantic or the limits check reports it.
_TAGS_AFTER: list[tuple[frozenset[str], frozenset[str]]] = [
    (frozenset({"protocol"}), frozenset(k.value for k in ProtocolKind)),
    (frozenset(f.value for f in Finger), frozenset(t.value for t in Trajectory)),
]


def _strip_tags(loc: Sequence[Any]) -> list[Any]:
    out: list[Any] = []
    for part in loc:
        if isinstance(part, str) and part.startswith("function-"):
            continue
        prev = out[-1] if out else None
        if any(prev in before and part in tags for before, tags in _TAGS_AFTER):
            continue
        out.append(part)
    return out


def _loc_message(err: dict[str, Any]) -> FieldError:
    loc = _strip_tags(err.get("loc", ()))
    return field_error(loc, str(err.get("msg", "invalid")), str(err.get("type", "invalid")))


async def _validation_handler(request: Request, exc: RequestValidationError) -> JSONResponse:
    errors = [_loc_message(e) for e in exc.errors()]
    problem = invalid(errors).problem
    return _response(problem, request, None)


async def _database_handler(conn: Request | WebSocket, exc: Exception) -> JSONResponse | None:
    """503 when the database cannot serve the request now (:func:`app.db.errors.is_transient`:
    every pooled connection busy for the pool's timeout, the server unreachable, the file
    locked); the client may retry. Other database errors are faults: 500. A WebSocket
    (the live stream) is closed with 1013, "try again later"."""
    if not is_transient(exc):  # a fault: logged here, as this handler ends the error
        log.error("%s: database error", conn.url.path, exc_info=exc)
        return await _unexpected_handler(conn, exc)
    log.warning("%s: database unavailable: %s", conn.url.path, exc)
    if isinstance(conn, WebSocket):
        with contextlib.suppress(RuntimeError):  # already closed
            await conn.close(code=WS_TRY_AGAIN_LATER, reason="database unavailable")
        return None
    busy = isinstance(exc, PoolTimeoutError)
    problem = Problem(
        type=PROBLEM_URN + "database-unavailable",
        title="Database unavailable",
        status=503,
        detail=("the service is overloaded: no database connection became free in time"
                if busy else "the database could not be reached or is locked")
        + "; retry later",
    )  # fmt: skip
    return _response(problem, conn, {"Retry-After": str(DATABASE_RETRY_AFTER_S)})


async def _unexpected_handler(conn: Request | WebSocket, exc: Exception) -> JSONResponse | None:
    """500 as a problem document; the traceback is logged by the server (Starlette
    re-raises the error after this answer), not shown to the client."""
    if isinstance(conn, WebSocket):
        with contextlib.suppress(RuntimeError):
            await conn.close(code=WS_INTERNAL_ERROR, reason="internal error")
        return None
    problem = Problem(title="Internal server error", status=500,
                      detail="the service failed to answer; the error is logged")  # fmt: skip
    return _response(problem, conn, None)


def install(app: FastAPI) -> None:
    """Register the handlers that turn every error into a problem document."""
    app.add_exception_handler(ProblemError, _problem_handler)  # type: ignore[arg-type]
    app.add_exception_handler(StarletteHTTPException, _http_handler)  # type: ignore[arg-type]
    app.add_exception_handler(RequestValidationError, _validation_handler)  # type: ignore[arg-type]
    app.add_exception_handler(PoolTimeoutError, _database_handler)  # type: ignore[arg-type]
    app.add_exception_handler(DBAPIError, _database_handler)  # type: ignore[arg-type]
    app.add_exception_handler(Exception, _unexpected_handler)  # type: ignore[arg-type]


_PROBLEM_TEXT = {
    400: "Request body that cannot be read as JSON (not UTF-8, nested too deep)",
    401: "Not authenticated",
    403: "Not allowed for this role",
    404: "Not found or not visible to the caller",
    409: "Conflicts with the current state",
    413: "Request body larger than the service accepts (max_body_bytes)",
    422: "Invalid fields (listed in errors)",
    503: "Database unavailable or overloaded; retry after Retry-After seconds",
}


def problem_responses(*codes: int) -> dict[int | str, dict[str, Any]]:
    """OpenAPI entries documenting ``codes`` as problem documents."""
    return {
        code: {
            "model": Problem,
            "content": {PROBLEM_MEDIA_TYPE: {"schema": {"$ref": "#/components/schemas/Problem"}}},
            "description": _PROBLEM_TEXT[code],
        }
        for code in codes
    }
