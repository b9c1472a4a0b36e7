"""The calibration run's live read-out and the therapist's accept (the wizard's API).

Against the real-time emulator (the ``clinic`` of ``test_live_e2e``): while the finger is
held, ``GET .../calibration-runs/{id}`` shows the newest stroke and joint-B readings and
whether they are steady; a capture without ``apply_limits`` stores the calibration and
leaves the limits alone until ``/accept`` puts the design fit's in force. The stability
judgement itself is tested on constructed windows.
"""

from __future__ import annotations

import math
import time

from app.calibration.procedure import CalibrationRun, Condition
from tests.app.emulated_hand import Guide
from tests.app.test_live_e2e import CAL_PIN_MM, CAL_STROKE_MM, clinic  # noqa: F401 (fixture)


def _held_run(window: list[tuple[float, float, float]]) -> CalibrationRun:
    run = CalibrationRun(
        1, 1, "index", 1, 0, Condition(30.0, 20.0, "test"), None, 50.0, 30.0,
        None, "test", 0.0, 30.0,  # type: ignore[arg-type]
    )  # fmt: skip
    run.window.extend(window)
    return run


def test_steady_readings_at_the_stroke_are_stable_and_each_failing_criterion_is_named():
    steady = [(0.05 * k, 30.0 + 0.01 * (k % 3), 1.0 + 0.001 * (k % 2)) for k in range(40)]
    r = _held_run(steady).live()
    assert r.stable and r.unstable_because == ()
    assert r.samples == 20 and r.stroke_mm == steady[-1][1] and r.q_B == steady[-1][2]
    jitter = [(t, 30.0 + (0.8 if k % 2 else 0.0), q) for k, (t, s, q) in enumerate(steady)]
    r = _held_run(jitter).live()
    assert not r.stable and any("stroke varies by 0.80 mm" in w for w in r.unstable_because)
    turning = [(t, s, q + math.radians(0.2) * k) for k, (t, s, q) in enumerate(steady)]
    assert any("joint B varies" in w for w in _held_run(turning).live().unstable_because)
    off = [(t, s + 2.0, q) for t, s, q in steady]
    assert any("from the commanded" in w for w in _held_run(off).live().unstable_because)
    few = _held_run(steady[-5:]).live()
    assert not few.stable and "5 samples" in few.unstable_because[0]
    assert _held_run([]).live().unstable_because == ("no readings yet",)


def test_the_run_shows_live_readings_then_capture_waits_for_the_therapists_accept(clinic):  # noqa: F811
    base = f"/api/v1/patients/{clinic.patient_id}"
    with clinic.http() as c:
        m = c.post(f"{base}/finger-measurements",
                   json={"finger": "index", "proximal_mm": 48.5, "middle_mm": 30.0})  # fmt: skip
        assert m.status_code == 201, m.text
        r = c.post(f"{base}/calibration-runs", json={
            "finger": "index", "device_id": clinic.device_id, "measurement_id": m.json()["id"],
            "calibration_stroke_mm": CAL_STROKE_MM, "c2_stop_mm": CAL_PIN_MM})  # fmt: skip
        assert r.status_code == 201, r.text
        run_id = r.json()["run_id"]
        url = f"{base}/calibration-runs/{run_id}"
        before = c.get(f"{base}/limits").json()
        guide = Guide(clinic.plant, 0, CAL_STROKE_MM, CAL_PIN_MM)
        guide.guide(far_side_pip_deg=80.0)
        try:
            deadline = time.monotonic() + 10.0
            while True:
                now = c.get(url)
                assert now.status_code == 200, now.text
                readings = now.json()["readings"]
                if readings["stable"] or time.monotonic() > deadline:
                    break
                time.sleep(0.1)
            assert now.json()["state"] == "holding"
            assert readings["stable"], readings
            device = clinic.srv.app.state.sessions.hub.connection(clinic.device_id).device
            raw = device.latest().fingers[0].raw
            assert abs(readings["stroke_mm"] - CAL_STROKE_MM) <= 0.3
            assert abs(readings["stroke_mm"] - raw.stroke_mm) <= 0.3
            assert abs(readings["q_B_deg"] - math.degrees(raw.q_B)) <= 0.5
            assert 15 <= readings["samples"] <= 25  # one second at 20 Hz
            r = c.post(f"{url}/capture", json={"hold_s": 1.0, "apply_limits": False})
        finally:
            guide.release()
        assert r.status_code == 200, r.text
        cal = r.json()["calibration"]
        assert cal["status"] == "accepted", cal
        assert r.json()["limits"] is None
        assert c.get(f"{base}/limits").json() == before  # nothing in force yet
        after = c.get(url).json()
        assert (after["state"], after["calibration_id"], after["readings"]) == (
            "captured", cal["id"], None)  # fmt: skip
        assert c.post(f"{url}/capture", json={}).status_code == 409  # the finger is released
        accepted = c.post(f"{url}/accept")
        assert accepted.status_code == 200, accepted.text
        lim = accepted.json()
        fit = r.json()["design_fit"]["limits"]
        assert (lim["source"], lim["calibration_id"]) == ("calibration", cal["id"])
        assert lim["stroke_max_mm"] == fit["stroke_max_mm"]
        assert c.post(f"{url}/accept").status_code == 409  # once
        assert c.delete(url).status_code == 204
        assert c.get(url).status_code == 404
