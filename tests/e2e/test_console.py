"""The therapist's day in the browser, against ``exohand serve`` and its emulated device.

One scenario in order (each step needs the previous one): log in, find and register a
patient, set limits, run the calibration wizard, prescribe a passive protocol (first with a
stroke beyond the limits: the field shows the error), run it live and press the emergency
stop mid-session (the emulator's fingers stop), run another to completion, open progress
and download the PDF. Screenshots of every screen go to artifacts/screenshots/.
"""

from __future__ import annotations

import hashlib
import io
import time

import pytest
from playwright.sync_api import Page, expect
from pypdf import PdfReader

from device.design.fit import stop_for
from device.geometry import load_finger
from tests.e2e.conftest import Service, login, shot, wait_js

PATIENT = "E2E-001"
PROXIMAL_MM, MIDDLE_MM = 50.0, 30.0


def plot_fingerprint(page: Page) -> str:
    """Hash of the pixels of every live plot canvas (changes when the plots redraw)."""
    urls = page.evaluate(
        "[...document.querySelectorAll('.finger-plot canvas')].map(c => c.toDataURL())"
    )
    assert urls, "no live plot canvases"
    return hashlib.sha256("".join(urls).encode()).hexdigest()


def samples(page: Page) -> int:
    return int(page.evaluate("window.exohandLive ? window.exohandLive.model.samples : 0"))


@pytest.fixture(scope="module")
def therapist(browser, service: Service):
    ctx = browser.new_context(viewport={"width": 1280, "height": 900}, accept_downloads=True)
    page = ctx.new_page()
    problems: list[str] = []
    page.on("pageerror", lambda exc: problems.append(str(exc)))
    page.on(
        "response",
        lambda r: (
            problems.append(f"{r.status} {r.url}")
            if r.status >= 400 and "/api/" not in r.url
            else None
        ),
    )
    yield page, problems
    ctx.close()


def open_live_session(page: Page, service: Service, rx_name: str) -> int:
    """Schedule a session of prescription ``rx_name`` from the prescriptions tab."""
    page.get_by_role("link", name="Prescriptions").click()
    row = page.locator("tr", has_text=rx_name)
    row.get_by_role("button", name="Schedule session").click()
    page.wait_for_selector("#estop")
    return int(page.url.rsplit("/", 1)[1])


def test_therapist_console_end_to_end(therapist, service: Service):
    page, problems = therapist
    page.goto(f"{service.url}/")
    expect(page.get_by_role("heading", name="Log in")).to_be_visible()
    shot(page, "01-login")
    login(page, service, "therapist")
    expect(page.get_by_role("link", name="DEMO-001")).to_be_visible()

    # patient list with search
    page.get_by_label("Search").fill("nobody-like-this")
    expect(page.get_by_text("0 patients")).to_be_visible()
    page.get_by_label("Search").fill("demo")
    expect(page.get_by_role("link", name="DEMO-001")).to_be_visible()
    shot(page, "02-patient-list")

    # register a patient: a bad identifier is refused on its field first
    page.get_by_role("button", name="New patient").click()
    page.get_by_label("Identifier").fill("no spaces allowed")
    page.get_by_role("button", name="Register").click()
    expect(page.get_by_label("Identifier")).to_have_attribute("aria-invalid", "true")
    shot(page, "03-register-error")
    page.get_by_label("Identifier").fill(PATIENT)
    page.get_by_label("Diagnosis").fill("stroke, right hemiparesis")
    page.get_by_role("button", name="Register").click()
    expect(page.get_by_role("heading", name=f"Patient {PATIENT}")).to_be_visible()
    patient_id = int(page.url.rsplit("/", 1)[1])
    shot(page, "04-patient-record")

    # limits of the index finger
    page.get_by_role("link", name="Calibration").click()
    form = page.get_by_role("form", name="Set limits")
    form.get_by_label("Stroke max").fill("45")
    form.get_by_role("button", name="Save limits").click()
    expect(page.locator("table.limits tr[data-finger=index]")).to_contain_text("5.0 – 45.0")
    shot(page, "05-limits")

    # calibration wizard on the device's calibration run: first with a pin the therapist
    # names wrongly (5 mm): the estimate is refused with the reason; then with the finger
    # component's own locked stroke and the pin stop_for names for 50 mm: live readings,
    # stable, capture, estimate against the manual length, accept the derived limits
    page.get_by_role("link", name="Open the calibration wizard").click()
    page.fill("#cal-proximal", str(PROXIMAL_MM))
    page.fill("#cal-middle", str(MIDDLE_MM))
    page.fill("#cal-stop", "5")
    shot(page, "06-calibration-lengths")
    page.get_by_role("button", name="Next: hold the pose").click()
    expect(page.locator("[data-role=pin]")).to_contain_text("chosen by the therapist",
                                                            timeout=30_000)  # fmt: skip
    expect(page.locator(".stability.stable")).to_be_visible(timeout=30_000)
    page.get_by_role("button", name="Capture readings").click()
    result = page.get_by_role("region", name="Calibration result")
    expect(result).to_be_visible(timeout=15_000)
    shot(page, "08a-calibration-rejected")
    assert result.get_attribute("data-status") == "rejected", result.inner_text()
    expect(page.locator("[data-role=reason]")).not_to_be_empty()
    expect(page.get_by_role("button", name="Accept")).to_be_hidden()
    page.get_by_role("button", name="Change lengths or pin").click()
    page.fill("#cal-stop", "")
    page.get_by_role("button", name="Next: hold the pose").click()
    geom = load_finger("index")
    pin = stop_for(geom, PROXIMAL_MM)
    expect(page.locator("[data-role=pin]")).to_contain_text(
        f"{geom.calibration_stroke:.2f} mm stroke", timeout=30_000
    )
    expect(page.locator("[data-role=pin]")).to_contain_text(f"hole at {pin.c2:.2f} mm")
    expect(page.locator(".stability.stable")).to_be_visible(timeout=30_000)
    shown = float(page.locator("[data-readout=Stroke] .v").inner_text().split()[0])
    assert abs(shown - geom.calibration_stroke) < 1.0, (shown, geom.calibration_stroke)
    expect(page.locator("svg.mechanism [data-point]")).to_have_count(14)
    assert page.locator("svg.mechanism .target").count() == 1
    shot(page, "07-calibration-hold")
    page.get_by_role("button", name="Capture readings").click()
    expect(result).to_be_visible(timeout=15_000)
    shot(page, "08-calibration-result")
    assert result.get_attribute("data-status") == "accepted", result.inner_text()
    expect(page.locator("[data-result='Manual proximal length']")).to_have_text("50.0 mm")
    page.get_by_role("button", name="Accept").click()
    expect(page.locator("table.limits tr[data-finger=index]")).to_contain_text("calibration")

    # prescription: a stroke beyond the limits is refused on its field, then fixed
    page.get_by_role("link", name="Prescriptions").click()
    page.get_by_role("link", name="New prescription").click()
    page.get_by_label("Name").fill("ramp e2e")
    reps = page.locator('[data-field="body.protocol.repetitions"]')
    reps.fill("30")
    page.locator('[data-field="body.protocol.sets"]').fill("1")
    page.locator('[data-field="body.protocol.rest_between_sets_s"]').fill("0")
    to_stroke = page.locator('[data-field="body.protocol.fingers.index.to_stroke_mm"]')
    to_stroke.fill("49")
    page.locator('[data-field="body.protocol.fingers.index.speed_mm_s"]').fill("20")
    page.locator('[data-field="body.protocol.fingers.index.hold_s"]').fill("0.2")
    page.get_by_role("button", name="Prescribe").click()
    expect(to_stroke).to_have_attribute("aria-invalid", "true")
    expect(page.locator(".error-summary")).to_contain_text("outside the index finger")
    shot(page, "09-prescription-error")
    to_stroke.fill("30")
    page.get_by_role("button", name="Prescribe").click()
    expect(page.get_by_role("row", name="ramp e2e")).to_be_visible()
    shot(page, "10-prescriptions")

    # first run: live, then the emergency stop by keyboard mid-session
    session_id = open_live_session(page, service, "ramp e2e")
    page.get_by_role("button", name="Start").click()
    wait_js(page, "window.exohandLive && window.exohandLive.model.samples > 40", 30)
    first = plot_fingerprint(page)
    n_first = samples(page)
    time.sleep(1.0)
    assert samples(page) >= n_first + 10, "telemetry stopped arriving"
    assert plot_fingerprint(page) != first, "the live plots did not change"
    assert page.locator("#estop").is_visible()
    shot(page, "11-live-running")
    page.keyboard.press("Escape")
    wait_js(page, "window.exohandLive.model.state === 'aborted'", 10)
    expect(page.locator(".events li.alarm").first).to_contain_text("emergency stop")
    expect(page.get_by_text("Emergency stop: the device has stopped.")).to_be_visible()
    shot(page, "12-live-estop")
    token = page.evaluate("sessionStorage.getItem('exohand.token')")
    session = service.api("GET", f"/patients/{patient_id}/sessions/{session_id}", token).json()
    assert session["state"] == "aborted" and "emergency stop" in session["abort_reason"]
    events = service.api(
        "GET", f"/patients/{patient_id}/sessions/{session_id}/events", token
    ).json()["items"]
    assert any(e["kind"] == "estop" for e in events)
    tel = service.api(
        "GET", f"/patients/{patient_id}/sessions/{session_id}/telemetry", token
    ).json()
    strokes = [row[0] for row in tel["stroke_mm"]]
    assert max(strokes) - min(strokes) > 5.0, "the finger was not moving before the stop"
    stopped_at_mm = strokes[-1]  # the last frame recorded, at most one frame before the stop
    reading = service.api("GET", f"/patients/{patient_id}/sessions/{session_id}/live", token)
    assert reading.json()["live"] is False

    # second run to completion
    page.goto(f"{service.url}/#/patients/{patient_id}/prescriptions")
    rx_row = page.locator("tr", has_text="ramp e2e")
    rx_row.get_by_role("link", name="ramp e2e").click()
    page.locator('[data-field="body.protocol.repetitions"]').fill("2")
    page.get_by_role("button", name="Save changes").click()
    expect(page.get_by_role("row", name="ramp e2e")).to_be_visible()
    second_id = open_live_session(page, service, "ramp e2e")
    page.get_by_role("button", name="Start").click()
    wait_js(page, "window.exohandLive && window.exohandLive.model.state === 'completed'", 60)
    tel = service.api("GET", f"/patients/{patient_id}/sessions/{second_id}/telemetry", token).json()
    # the finger stayed where the e-stop left it (the idle actuator holds by its gearbox; an
    # abort without the stop would have retreated to the open pose): within 2 mm, two frames
    # of the 20 mm/s ramp
    assert abs(tel["stroke_mm"][0][0] - stopped_at_mm) < 2.0, (tel["stroke_mm"][0], stopped_at_mm)
    summary = page.get_by_role("region", name="Session summary")
    expect(summary).to_contain_text("completed: 2 of 2 repetitions")
    shot(page, "13-live-completed")

    # progress and the PDF
    page.goto(f"{service.url}/#/patients/{patient_id}/progress")
    expect(page.locator("figure.chart[data-finger=index]")).to_be_visible()
    expect(page.get_by_role("table", name="Session table")).to_contain_text("aborted")
    shot(page, "14-progress")
    page.get_by_role("link", name="Reports").click()
    with page.expect_download() as dl:
        page.get_by_role("button", name="Progress report (PDF)").click()
    pdf = dl.value.path().read_bytes()
    assert pdf.startswith(b"%PDF-")
    text = " ".join(p.extract_text() for p in PdfReader(io.BytesIO(pdf)).pages)
    assert f"Progress report: patient {PATIENT}" in text
    assert "index finger: RoM (deg) per session" in " ".join(text.split())
    shot(page, "15-reports")
    assert problems == []
