"""Request bodies larger than ``Settings.max_body_bytes`` are refused with 413 (pure ASGI).

The largest documents the API takes are a calibration's raw samples (2 x 2000 numbers,
about 80 kB as JSON) and an EMG calibration document (``device.emg.calibration``: a few
kB for 16 channels), so one limit serves every route; the default, 2 MiB, leaves a wide
margin. The middleware counts the bytes as they arrive, so a body without
``Content-Length`` (chunked) is cut off too, at the limit, not read to its end:

* a declared ``Content-Length`` above the limit is answered at once, the body unread;
* otherwise the bytes of each ``http.request`` message are counted; past the limit the
  application is told the client went away (``http.disconnect``) and whatever it answers
  is replaced by the 413.

The answer is a problem document (``application/problem+json``, type
``urn:exohand:problem:too-large``) like every other error of the service.
"""

from __future__ import annotations

import json

from starlette.datastructures import Headers
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from app.api.problems import PROBLEM_MEDIA_TYPE, PROBLEM_URN, Problem

DEFAULT_MAX_BODY_BYTES = 2 * 1024 * 1024


def too_large_body(limit: int, path: str) -> bytes:
    """The 413 problem document for a body over ``limit`` bytes sent to ``path``."""
    problem = Problem(
        type=PROBLEM_URN + "too-large",
        title="Content too large",
        status=413,
        detail=f"the request body exceeds the service's limit of {limit} bytes",
        instance=path,
    )
    return json.dumps(problem.model_dump(mode="json")).encode()


class BodyLimitMiddleware:
    """Answer 413 to HTTP requests whose body exceeds ``max_body_bytes`` (bytes)."""

    def __init__(self, app: ASGIApp, max_body_bytes: int = DEFAULT_MAX_BODY_BYTES) -> None:
        if max_body_bytes < 0:
            raise ValueError("max_body_bytes must be >= 0")
        self.app = app
        self.max_body_bytes = max_body_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        limit = self.max_body_bytes
        declared = _content_length(scope)
        if declared is not None and declared > limit:
            await _send_too_large(send, limit, scope.get("path", ""))
            return
        received = 0
        exceeded = False
        response_started = False

        async def counting_receive() -> Message:
            nonlocal received, exceeded
            if exceeded:
                return {"type": "http.disconnect"}
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > limit:
                    exceeded = True
                    return {"type": "http.disconnect"}
            return message

        async def guarded_send(message: Message) -> None:
            nonlocal response_started
            if exceeded and not response_started:
                return  # the 413 goes out instead, below
            if message["type"] == "http.response.start":
                response_started = True
            await send(message)

        try:
            await self.app(scope, counting_receive, guarded_send)
        except Exception:
            if not exceeded or response_started:
                raise
        if exceeded and not response_started:
            await _send_too_large(send, limit, scope.get("path", ""))


def _content_length(scope: Scope) -> int | None:
    value = Headers(scope=scope).get("content-length")
    if value is None:
        return None
    try:
        return int(value)
    except ValueError:
        return None


async def _send_too_large(send: Send, limit: int, path: str) -> None:
    body = too_large_body(limit, path)
    await send(
        {
            "type": "http.response.start",
            "status": 413,
            "headers": [
                (b"content-type", PROBLEM_MEDIA_TYPE.encode()),
                (b"content-length", str(len(body)).encode()),
                (b"connection", b"close"),
            ],
        }
    )
    await send({"type": "http.response.body", "body": body})
