"""The live session page opened on a 4-finger passive session, for the tests that feed it
synthetic telemetry through the page's own message path (``window.exohandLive``)."""

from __future__ import annotations

from playwright.sync_api import Page, expect

from tests.e2e.conftest import Service, login

FOUR = {
    "kind": "passive",
    "repetitions": 10,
    "sets": 1,
    "rest_between_sets_s": 0,
    "fingers": {
        f: {"trajectory": "ramp", "from_stroke_mm": 10, "to_stroke_mm": 40, "speed_mm_s": 10,
            "hold_s": 1}
        for f in ("index", "middle", "ring", "little")
    },
}  # fmt: skip


def open_live(page: Page, service: Service, name: str) -> None:
    """As the therapist: prescribe FOUR (named ``name``), schedule a session of it and open
    its live page with the four finger plots shown."""
    staff = service.token("therapist@exohand.local")
    rx = service.api(
        "POST", "/patients/1/prescriptions", staff, json={"name": name, "protocol": FOUR}
    ).json()
    s = service.api(
        "POST", "/patients/1/sessions", staff, json={"prescription_id": rx["id"]}
    ).json()
    login(page, service, "therapist")
    expect(page.get_by_role("link", name="DEMO-001")).to_be_visible()
    page.goto(f"{service.url}/#/patients/1/sessions/{s['id']}")
    expect(page.locator(".finger-plot")).to_have_count(4)
