"""The live page when the viewer's access ends (issue 11 item 5): the server sends
``access_revoked`` and closes the stream with 1008; the page says why, as an alert, and
does not reconnect."""

from __future__ import annotations

import time

from playwright.sync_api import Page

from tests.e2e.conftest import Service, wait_js
from tests.e2e.live_page import open_live

STATUS = "window.exohandLive.linkStatus"
LOGOUT = """() => fetch('/api/v1/auth/logout', {method: 'POST',
  headers: {Authorization: 'Bearer ' + sessionStorage.getItem('exohand.token')}})
  .then((r) => r.status)"""


def test_a_revoked_viewer_is_told_why_and_does_not_reconnect(page: Page, service: Service):
    open_live(page, service, "revoked view")
    wait_js(page, f"{STATUS}.textContent === 'stream connected'")
    opened: list[str] = []
    page.on("websocket", lambda ws: opened.append(ws.url))
    assert page.evaluate(LOGOUT) == 204  # the page's own token, as another tab would
    text = wait_js(
        page,
        f"{STATUS}.textContent.includes('access ended') && {STATUS}.textContent",
        timeout_s=1.0 + 1.0,  # the server's bound and the page's own delay
    )
    assert text == "stream closed: access ended: the token was revoked"
    assert page.evaluate(f"{STATUS}.getAttribute('role')") == "alert"
    time.sleep(2.0)  # the first reconnect would have come after 0.5 s
    assert page.evaluate("window.exohandLive.stream.ws") is None
    assert page.evaluate(f"{STATUS}.textContent") == text
    assert opened == []
