"""The live view's per-channel EMG quality panel, from the service's own stream.

A service of its own replays a forearm recording with electrode 2 dead and electrode 5
saturated (``EXOHAND_EMG_SOURCE=replay:...``); the therapist runs an EMG-mirrored session on
the emulated device and the panel names channel 2 flat and channel 5 saturated while the
other six read ok.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from playwright.sync_api import Page, expect

from device.emg.recording import RecordingWriter
from device.emg.stream import EmgChunk
from tests.app.test_emg_sources_service import LENGTHS, LIMITS, exercise_signal, patient_calibration
from tests.e2e.conftest import Service, login, shot, start_service, stop_service

DEAD, SATURATED = 2, 5  # not among the calibration's selected electrodes


@pytest.fixture(scope="module")
def faulty_service(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Service]:
    tmp = tmp_path_factory.mktemp("emg-quality")
    x = exercise_signal()
    x[:, DEAD] = 0.0
    x[:, SATURATED] = np.clip(50.0 * x[:, SATURATED] + 60.0, -128.0, 127.0)
    path = Path(tmp) / "faulty.exoemg"
    writer = RecordingWriter(path, channels=8, nominal_rate_hz=200.0, source={"test": "faulty"})
    stamps = np.arange(len(x)) / 200.0
    for i in range(0, len(x), 20):
        writer.emg(EmgChunk(x[i : i + 20], stamps[i : i + 20], 8, 200.0))
    writer.close()
    svc = start_service(tmp, {"EXOHAND_EMG_SOURCE": f"replay:{path}"})
    yield svc
    stop_service(svc)


def test_a_dead_and_a_saturated_electrode_show_in_the_live_panel(page: Page, faulty_service):
    svc = faulty_service
    staff = svc.token("therapist@exohand.local")
    base = "/patients/1"
    for finger, (proximal, middle) in LENGTHS.items():
        assert svc.api("PUT", f"{base}/limits/{finger}", staff, json=LIMITS).status_code == 200
        r = svc.api("POST", f"{base}/finger-measurements", staff,
                    json={"finger": finger, "proximal_mm": proximal, "middle_mm": middle})
        assert r.status_code == 201, r.text  # fmt: skip
    cal = svc.api("POST", f"{base}/emg-calibrations", staff, json=patient_calibration())
    assert cal.status_code == 201, cal.text
    protocol = {"kind": "emg_mirrored", "emg_calibration_id": cal.json()["id"], "gain": 1.0,
                "fingers": ["index", "middle"], "duration_s": 12.0, "max_stroke_mm": 12.0}
    rx = svc.api("POST", f"{base}/prescriptions", staff,
                 json={"name": "mirror", "protocol": protocol})  # fmt: skip
    assert rx.status_code == 201, rx.text
    s = svc.api("POST", f"{base}/sessions", staff,
                json={"prescription_id": rx.json()["id"], "device_id": 1})  # fmt: skip
    assert s.status_code == 201, s.text

    login(page, svc, "therapist")
    expect(page.get_by_role("link", name="DEMO-001")).to_be_visible()
    page.goto(f"{svc.url}/#/patients/1/sessions/{s.json()['id']}")
    panel = page.get_by_role("region", name="EMG channel quality")
    expect(panel).to_be_hidden()  # no report yet
    page.get_by_role("button", name="Start").click()
    expect(panel).to_be_visible(timeout=20_000)
    rows = panel.locator("tbody tr")
    expect(rows).to_have_count(8)
    expect(panel.locator(f"tr[data-channel='{DEAD}']")).to_have_attribute("data-flags", "flat")
    expect(panel.locator(f"tr[data-channel='{SATURATED}']")).to_have_attribute(
        "data-flags", "saturated"
    )
    expect(panel.locator(f"tr[data-channel='{DEAD}']")).to_contain_text("electrode off or dead")
    for k in range(8):
        if k not in (DEAD, SATURATED):
            expect(panel.locator(f"tr[data-channel='{k}']")).to_have_attribute("data-flags", "")
    summary = panel.locator("[data-role=emg-quality-summary]")
    expect(summary).to_contain_text(f"channel {DEAD} flat")
    expect(summary).to_contain_text(f"channel {SATURATED} saturated")
    shot(page, "16-live-emg-quality")
    page.keyboard.press("Escape")  # leave the device stopped for whoever comes next
