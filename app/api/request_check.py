"""What no request may carry, whatever its schema: checked once for every API route.

* NUL characters (``\\u0000``) and lone UTF-16 surrogates in any string of the path, the
  query or a JSON body (keys included): PostgreSQL refuses NUL in text, and neither
  database can store a string that is not valid Unicode;
* query parameters the route does not declare (refused like unknown body fields);
* NaN and Infinity anywhere in a JSON body, free-form documents (EMG calibrations) included:
  Python's ``json`` reads the tokens ``NaN``, ``Infinity`` and ``-Infinity`` (and ``1e999``
  as infinity), which JSON does not have and PostgreSQL's JSON types refuse.

Each offending value is a field error located as pydantic locates its own (``body``,
``query`` or ``path``, then the keys and list indices down to it): a 422 problem document
through :func:`app.api.problems._validation_handler`. On a WebSocket the path and query are
checked and the connection is refused with 1008 (policy violation).

The check is a dependency of the ``/api/v1`` router, so it runs first on every route (it
reveals nothing but what the caller sent). It reads the JSON body only of routes that take
one, which FastAPI has parsed already (``Request.json`` is cached): it adds one walk of the
document, iterative (no recursion on deep documents).
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterator, Mapping
from typing import Any

from fastapi import WebSocketException
from fastapi.exceptions import RequestValidationError
from starlette.requests import HTTPConnection, Request
from starlette.websockets import WebSocket

MAX_REPORTED = 20  # field errors listed at most per request
WS_POLICY_VIOLATION = 1008
_BAD_TEXT = re.compile("[\x00\ud800-\udfff]")
_NUL_MESSAGE = "NUL characters (\\u0000) are not allowed"
_SURROGATE_MESSAGE = "lone UTF-16 surrogates are not valid Unicode text"
_NON_FINITE_MESSAGE = "NaN and Infinity are not numbers: JSON numbers must be finite"

Loc = tuple[str | int, ...]


def _text_error(loc: Loc, value: str) -> dict[str, Any] | None:
    found = _BAD_TEXT.search(value)
    if found is None:
        return None
    nul = found.group() == "\x00"
    return {
        "type": "string_nul" if nul else "string_unicode",
        "loc": loc,
        "msg": _NUL_MESSAGE if nul else _SURROGATE_MESSAGE,
        "input": value,
    }


def document_errors(root: Loc, doc: Any) -> Iterator[dict[str, Any]]:
    """Errors of a parsed JSON document: bad strings (values and keys) and non-finite
    floats, each located under ``root``. Iterative: any depth json.loads accepted."""
    stack: list[tuple[Loc, Any]] = [(root, doc)]
    while stack:
        loc, value = stack.pop()
        if isinstance(value, str):
            err = _text_error(loc, value)
            if err is not None:
                yield err
        elif isinstance(value, float):
            if not math.isfinite(value):
                yield {"type": "finite_number", "loc": loc, "msg": _NON_FINITE_MESSAGE,
                       "input": str(value)}  # fmt: skip
        elif isinstance(value, dict):
            items = list(value.items())
            for key, item in reversed(items):  # reversed: errors come out in document order
                key_error = _text_error((*loc, key), key) if isinstance(key, str) else None
                if key_error is not None:
                    yield key_error
                stack.append(((*loc, key), item))
        elif isinstance(value, list):
            stack.extend(((*loc, i), item) for i, item in reversed(list(enumerate(value))))


def _params_errors(kind: str, params: Mapping[str, str] | Any) -> Iterator[dict[str, Any]]:
    """Bad text in path or query parameters (names and values)."""
    items = params.multi_items() if hasattr(params, "multi_items") else params.items()
    for name, value in items:
        for text in (name, value):
            if isinstance(text, str):
                err = _text_error((kind, name), text)
                if err is not None:
                    yield err
                    break


def _is_json(request: Request) -> bool:
    content_type = request.headers.get("content-type", "")
    media = content_type.split(";", 1)[0].strip().lower()
    return media.startswith("application/") and (
        media == "application/json" or media.endswith("+json")
    )


_DECLARED: dict[int, frozenset[str]] = {}  # query parameter names per route (id), built once


def _declared_query(route: Any) -> frozenset[str] | None:
    """The query parameters ``route`` declares, its dependencies' included (None: not an
    API route, nothing to compare with)."""
    dependant = getattr(route, "dependant", None)
    if dependant is None:
        return None
    names = _DECLARED.get(id(route))
    if names is None:
        found: set[str] = set()
        stack = [dependant]
        while stack:  # the route's own parameters and every (sub-)dependency's
            current = stack.pop()
            found.update(p.alias for p in current.query_params)
            stack.extend(current.dependencies)
        names = _DECLARED[id(route)] = frozenset(found)
    return names


def _unknown_query_errors(conn: HTTPConnection) -> Iterator[dict[str, Any]]:
    """An undeclared query parameter is refused (a misspelt ``ofset`` would otherwise be
    dropped silently, as unknown body fields are refused by ``app.schemas.common.In``)."""
    declared = _declared_query(conn.scope.get("route"))
    if declared is None:
        return
    for name in dict.fromkeys(conn.query_params.keys()):
        if name not in declared:
            yield {"type": "extra_forbidden", "loc": ("query", name),
                   "msg": "unknown query parameter", "input": conn.query_params[name]}  # fmt: skip


async def check_request(conn: HTTPConnection) -> None:
    """Refuse a request carrying NUL, invalid Unicode or non-finite numbers, or an unknown
    query parameter (422; a WebSocket: closed with 1008)."""
    errors = [
        *_params_errors("path", conn.path_params),
        *_params_errors("query", conn.query_params),
    ]
    if isinstance(conn, WebSocket):
        if errors:
            raise WebSocketException(WS_POLICY_VIOLATION, f"{errors[0]['msg']} in "
                                     + ".".join(str(p) for p in errors[0]["loc"]))  # fmt: skip
        return
    errors.extend(_unknown_query_errors(conn))
    route = conn.scope.get("route")
    if (
        isinstance(conn, Request)
        and getattr(route, "body_field", None) is not None
        and _is_json(conn)
    ):
        try:
            body = await conn.json()  # FastAPI parsed (and cached) it before its dependencies
        except (ValueError, RecursionError):  # not JSON: FastAPI has refused it already
            body = None
        errors.extend(document_errors(("body",), body))
    if errors:
        raise RequestValidationError(errors[:MAX_REPORTED])
