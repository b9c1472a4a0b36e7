"""The patient's screens: only their own record, today's exercise, their progress."""

from __future__ import annotations

import time

from playwright.sync_api import Page, expect

from tests.e2e.conftest import Service, login, shot

PASSIVE = {
    "kind": "passive",
    "repetitions": 5,
    "sets": 1,
    "rest_between_sets_s": 0,
    "fingers": {
        "index": {
            "trajectory": "ramp",
            "from_stroke_mm": 10,
            "to_stroke_mm": 30,
            "speed_mm_s": 10,
            "hold_s": 1,
        }
    },
}


def _prepare(service: Service, staff: str, name: str, protocol: dict) -> tuple[int, dict]:
    """The demo patient's index finger measured, a prescription and its session scheduled
    on the demo device (the therapist's part; the patient then starts it at home)."""
    demo = next(
        p
        for p in service.api("GET", "/patients", staff).json()["items"]
        if p["identifier"] == "DEMO-001"
    )
    r = service.api(
        "POST",
        f"/patients/{demo['id']}/finger-measurements",
        staff,
        json={"finger": "index", "proximal_mm": 50.0, "middle_mm": 30.0},
    )
    assert r.status_code == 201, r.text
    rx = service.api(
        "POST",
        f"/patients/{demo['id']}/prescriptions",
        staff,
        json={"name": name, "protocol": protocol},
    ).json()
    session = service.api(
        "POST",
        f"/patients/{demo['id']}/sessions",
        staff,
        json={"prescription_id": rx["id"], "device_id": 1},
    ).json()
    return demo["id"], session


def _strokes(page: Page) -> list[float]:
    """The index stroke of every sample the page has drawn so far (mm)."""
    return page.evaluate(
        """() => {
            const m = window.exohandLive && window.exohandLive.model;
            const v = m && m.latest.index;
            return v ? [v.stroke_mm] : [];
        }"""
    )


def test_a_patient_sees_only_their_own_data_and_starts_todays_exercise(
    page: Page, service: Service
):
    staff = service.token("therapist@exohand.local")
    pid, session = _prepare(service, staff, "Morning opening", {**PASSIVE, "repetitions": 2})
    unassigned = service.api(  # scheduled without a device: nothing for the patient to start
        "POST",
        f"/patients/{pid}/sessions",
        staff,
        json={"prescription_id": session["prescription_id"]},
    ).json()
    other = service.api(
        "POST", "/patients", staff, json={"identifier": "OTHER-9", "affected_hand": "left"}
    ).json()

    login(page, service, "patient")
    expect(page.get_by_role("heading", name="Hello, Demo Patient")).to_be_visible()
    card = page.locator(f"article[data-session='{session['id']}']")
    expect(card).to_contain_text("Morning opening")
    expect(card).to_contain_text("2 repetitions × 1 sets, index finger")
    expect(card.get_by_role("button", name="Start")).to_be_visible()
    waiting = page.locator(f"article[data-session='{unassigned['id']}']")
    expect(waiting).to_contain_text("has not chosen the device")
    expect(waiting.get_by_role("button")).to_have_count(0)
    shot(page, "20-patient-today")

    # the staff console is not reachable, and the API shows nothing of anyone else
    page.goto(f"{service.url}/#/patients")
    expect(page.get_by_role("heading", name="Hello, Demo Patient")).to_be_visible()
    seen = page.evaluate(
        """async (otherId) => {
            const h = {Authorization: `Bearer ${sessionStorage.getItem('exohand.token')}`};
            const list = await (await fetch('/api/v1/patients', {headers: h})).json();
            const other = await fetch(`/api/v1/patients/${otherId}`, {headers: h});
            return {ids: list.items.map(p => p.identifier), other: other.status};
        }""",
        other["id"],
    )
    assert seen == {"ids": ["DEMO-001"], "other": 404}

    page.get_by_role("link", name="See my progress").click()
    expect(page.get_by_role("heading", name="My progress")).to_be_visible()
    shot(page, "21-patient-progress")
    page.set_viewport_size({"width": 768, "height": 1024})  # a tablet held upright
    page.goto(f"{service.url}/#/home")
    expect(card.get_by_role("button", name="Start")).to_be_in_viewport()
    shot(page, "22-patient-tablet")
    for _ in range(20):  # keyboard only: Tab to the exercise's button and press Enter
        page.keyboard.press("Tab")
        if page.evaluate("document.activeElement.textContent") == "Start":
            break
    else:
        raise AssertionError("the Start button is not reachable by keyboard")
    page.keyboard.press("Enter")

    # the patient's own start: the live target screen follows the emulated finger
    # (the page waits up to 45 s while the device finishes retreating from a previous stop)
    expect(page).to_have_url(f"{service.url}/#/home/sessions/{session['id']}", timeout=60_000)
    expect(page.get_by_role("heading", name="Follow the green line")).to_be_visible()
    target = page.locator("svg.target-view [data-role=target]")
    expect(target).to_have_attribute("visibility", "visible", timeout=10_000)
    seen_mm: list[float] = []
    deadline = time.monotonic() + 20.0
    while time.monotonic() < deadline:  # the ramp goes 10 -> 30 mm at 10 mm/s
        seen_mm += _strokes(page)
        if seen_mm and max(seen_mm) - min(seen_mm) > 10.0:
            break
        page.wait_for_timeout(100)
    assert seen_mm and max(seen_mm) - min(seen_mm) > 10.0, f"the finger did not move: {seen_mm}"
    shot(page, "23-patient-started-live")
    expect(page.get_by_text("Well done: you finished every repetition!")).to_be_visible(
        timeout=60_000
    )
    expect(page.locator("[data-summary]")).to_contain_text("You did 2 of 2 repetitions")
    started = service.api("GET", f"/patients/{pid}/sessions/{session['id']}", staff).json()
    assert started["state"] == "completed" and started["device_id"] == 1


def test_a_patient_pauses_continues_and_finishes_early_with_a_plain_summary(
    page: Page, service: Service
):
    staff = service.token("therapist@exohand.local")
    pid, s = _prepare(service, staff, "Long openings", {**PASSIVE, "repetitions": 20})
    login(page, service, "patient")
    card = page.locator(f"article[data-session='{s['id']}']")
    card.get_by_role("button", name="Start").click()  # may wait for the previous retreat
    expect(page.get_by_role("heading", name="Follow the green line")).to_be_visible(
        timeout=60_000
    )
    target = page.locator("svg.target-view [data-role=target]")
    expect(target).to_have_attribute("visibility", "visible", timeout=10_000)
    shot(page, "24-patient-live")
    page.get_by_role("button", name="Pause").click()
    expect(page.get_by_role("button", name="Continue")).to_be_visible(timeout=10_000)
    expect(page.get_by_role("button", name="Pause")).to_be_hidden()
    held = _strokes(page)
    page.wait_for_timeout(1500)
    assert abs(_strokes(page)[0] - held[0]) < 1.0, "the finger moved while paused"
    page.get_by_role("button", name="Continue").click()
    expect(page.get_by_role("button", name="Pause")).to_be_visible(timeout=10_000)
    page.get_by_role("button", name="Finish now").click()
    expect(page.get_by_text("Good work today!")).to_be_visible(timeout=20_000)
    expect(page.locator("[data-summary]")).to_contain_text("of 20 repetitions")
    shot(page, "25-patient-summary")
    actions = [
        e["detail"].get("action")
        for e in service.api(
            "GET", "/audit-events", service.token("admin@exohand.local"),
            params={"patient_id": pid, "limit": 200},
        ).json()["items"]
        if e["resource_type"] == "therapy_session"
        and e["resource_id"] == str(s["id"])
        and e["actor_role"] == "patient"
    ]  # fmt: skip
    assert {"start", "pause", "resume", "stop"} <= set(actions), actions
