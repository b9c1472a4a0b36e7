"""Live sessions end to end over HTTP and WebSockets against the real-time emulator.

The service runs with uvicorn on a TCP port; the device is ``emulator://``: the DSP twin on
its 1 kHz wall-clock schedule in this process, behind a TCP port, reached through the
serial driver. The tests read the emulator's plant for the truth: the finger's true joint
angles, the actuator's speed, the board's latched faults.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass

import pytest

from app.db.enums import Role
from app.db.models import User
from app.main import create_app
from device.contract import FaultCode, Mode
from tests.app.conftest import PASSWORD, settings_for
from tests.app.emulated_hand import Guide
from tests.app.live_server import ServerThread, Viewer, login, stalled_viewer

# The therapist names the stroke and pin used (the request may), so the test does not hang
# on the geometry data's calibration pins, still being revised (the index data as first
# committed, 42 mm with the pin at 40 mm, was not reachable): the 50 mm design finger meets
# a pin at 20 mm at 30 mm of stroke at MCP 50 / PIP 25 deg, well inside its motion.
CAL_STROKE_MM, CAL_PIN_MM = 30.0, 20.0


def ramp(reps: int, sets: int, lo: float = 10.0, hi: float = 35.0) -> dict:
    return {
        "kind": "passive",
        "repetitions": reps,
        "sets": sets,
        "rest_between_sets_s": 0.5,
        "fingers": {
            "index": {
                "trajectory": "ramp",
                "from_stroke_mm": lo,
                "to_stroke_mm": hi,
                "speed_mm_s": 20.0,
                "hold_s": 0.5,
            }
        },
    }


@dataclass
class Clinic:
    srv: ServerThread
    tokens: dict[str, str]
    patient_id: int
    device_id: int

    def http(self, who: str = "therapist"):
        return self.srv.client(self.tokens[who])

    @property
    def plant(self):
        conn = self.srv.app.state.sessions.hub.connection(self.device_id)
        return conn.board.plant

    @property
    def twin(self):
        return self.srv.app.state.sessions.hub.connection(self.device_id).board.link.twin

    def schedule(self, protocol: dict) -> int:
        with self.http() as c:
            rx = c.post(f"/api/v1/patients/{self.patient_id}/prescriptions",
                        json={"name": "rx", "protocol": protocol})  # fmt: skip
            assert rx.status_code == 201, rx.text
            s = c.post(
                f"/api/v1/patients/{self.patient_id}/sessions",
                json={"prescription_id": rx.json()["id"], "device_id": self.device_id},
            )
            assert s.status_code == 201, s.text  # fmt: skip
            return int(s.json()["id"])

    def viewer(self, session_id: int, who: str = "therapist") -> Viewer:
        v = Viewer(self.srv.ws_url(self.patient_id, session_id), self.tokens[who]).start()
        v.wait_for(lambda m: m["type"] == "hello", 10.0)
        return v

    def start(self, session_id: int) -> dict:
        with self.http() as c:
            r = c.post(f"/api/v1/patients/{self.patient_id}/sessions/{session_id}/start", json={})
        assert r.status_code == 200, r.text
        return r.json()


@pytest.fixture(scope="module")
def clinic(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Clinic]:
    """A service on a port, a patient with a linked account, an emulated device, and the
    index finger measured and calibrated through the device."""
    url = f"sqlite:///{tmp_path_factory.mktemp('live') / 'exohand.db'}"
    app = create_app(settings_for(url))
    with ServerThread(app) as srv:
        with app.state.session_factory() as db:
            for key, role in (("admin", Role.ADMIN), ("therapist", Role.THERAPIST),
                              ("patient", Role.PATIENT)):  # fmt: skip
                db.add(User(email=f"{key}@live.test", full_name=key, role=role,
                            password_hash=app.state.hasher.hash(PASSWORD)))  # fmt: skip
            db.commit()
        tokens = {k: login(srv.base, f"{k}@live.test", PASSWORD)
                  for k in ("admin", "therapist", "patient")}  # fmt: skip
        with srv.client(tokens["admin"]) as c:
            dev = c.post("/api/v1/devices", json={
                "serial": "EMU-LIVE", "fingers_fitted": ["index", "middle", "ring", "little"],
                "connection_url": "emulator://"})  # fmt: skip
            assert dev.status_code == 201, dev.text
        with srv.client(tokens["therapist"]) as c:
            p = c.post("/api/v1/patients", json={"identifier": "LIVE-1", "affected_hand": "right"})
            assert p.status_code == 201, p.text
        pid = p.json()["id"]
        with srv.client(tokens["admin"]) as c:
            me = c.get("/api/v1/users", params={"limit": 200}).json()["items"]
            patient_user = next(u for u in me if u["email"] == "patient@live.test")
            r = c.put(f"/api/v1/patients/{pid}/account", json={"user_id": patient_user["id"]})
            assert r.status_code == 200, r.text
        yield Clinic(srv, tokens, pid, dev.json()["id"])


@pytest.fixture(scope="module")
def calibrated(clinic: Clinic) -> dict:
    """The index finger calibrated through the device: the therapist's guide puts the
    emulated finger on the pin; the service reads the sensors and derives the limits."""
    base = f"/api/v1/patients/{clinic.patient_id}"
    with clinic.http() as c:
        m = c.post(
            f"{base}/finger-measurements",
            json={"finger": "index", "proximal_mm": 48.5, "middle_mm": 30.0},
        )
        assert m.status_code == 201, m.text  # fmt: skip
        run = c.post(f"{base}/calibration-runs", json={
            "finger": "index", "device_id": clinic.device_id, "measurement_id": m.json()["id"],
            "calibration_stroke_mm": CAL_STROKE_MM, "c2_stop_mm": CAL_PIN_MM})  # fmt: skip
        assert run.status_code == 201, run.text
        assert abs(run.json()["stroke_reached_mm"] - CAL_STROKE_MM) <= 0.3
        guide = Guide(clinic.plant, 0, CAL_STROKE_MM, CAL_PIN_MM)
        guide.guide(far_side_pip_deg=80.0)
        try:
            r = c.post(f"{base}/calibration-runs/{run.json()['run_id']}/capture",
                       json={"hold_s": 1.0})  # fmt: skip
        finally:
            guide.release()
        assert r.status_code == 200, r.text
        assert r.json()["calibration"]["status"] == "accepted", r.json()["calibration"]
        return r.json()


def test_device_calibration_recovers_the_emulated_finger_and_derives_limits(clinic, calibrated):
    cal = calibrated["calibration"]
    true_proximal = clinic.plant.model(0).proximal_mm
    assert cal["status"] == "accepted", cal["rejection_reason"]
    assert cal["estimated_proximal_mm"] == pytest.approx(true_proximal, abs=0.3)
    assert cal["manual_proximal_mm"] == 48.5
    assert len(cal["samples"]["stroke_mm"]) >= 15  # 1 s of telemetry at 20 Hz
    fit = calibrated["design_fit"]
    lim = calibrated["limits"]
    assert fit["served"] is True
    assert lim["source"] == "calibration" and lim["calibration_id"] == cal["id"]
    assert lim["stroke_max_mm"] == pytest.approx(fit["limits"]["stroke_max_mm"])
    assert (lim["mcp_max_deg"], lim["pip_max_deg"]) == (
        fit["assisted_mcp_deg"],
        fit["assisted_pip_deg"],
    )


class TrueAngles:
    """Samples the plant's true joint angles at ~200 Hz while a session runs."""

    def __init__(self, clinic: Clinic) -> None:
        self.plant = clinic.plant
        self.q1: list[float] = []
        self.q2: list[float] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self._stop.is_set():
            st = self.plant.state(0)
            self.q1.append(st.q1)
            self.q2.append(st.q2)
            time.sleep(0.005)

    def __enter__(self) -> TrueAngles:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()


def test_a_full_session_streams_completes_and_its_rom_is_what_the_finger_did(clinic, calibrated):
    sid = clinic.schedule(ramp(reps=2, sets=2))
    therapist, patient = clinic.viewer(sid, "therapist"), clinic.viewer(sid, "patient")
    with TrueAngles(clinic) as truth:
        assert clinic.start(sid)["state"] == "running"
        # about 25 s of motion; the end (completed, or aborted with its reason) within 90 s
        end = therapist.wait_for(
            lambda m: m["type"] == "event" and m["state"] in ("completed", "aborted"), 90.0
        )
    assert end["state"] == "completed", end
    assert end["kind"] == "state" and end["message"] == "protocol completed"
    with clinic.http("patient") as c:
        summary = c.get(f"/api/v1/patients/{clinic.patient_id}/sessions/{sid}/summary").json()
    assert summary["state"] == "completed"
    assert summary["repetitions_completed"] == summary["repetitions_prescribed"] == 4
    (index,) = summary["fingers"]
    for name, q in (("passive_mcp", truth.q1), ("passive_pip", truth.q2)):
        true_lo, true_hi = math.degrees(min(q)), math.degrees(max(q))
        assert index[name]["min_deg"] == pytest.approx(true_lo, abs=1.0), name
        assert index[name]["max_deg"] == pytest.approx(true_hi, abs=1.0), name
        assert index[name]["rom_deg"] > 10.0
    assert index["active_mcp"] is None and index["patient_initiated_share"] is None
    assert 9.0 < summary["time_on_task_s"] < 30.0 and summary["paused_s"] == 0.0
    # Every viewer saw every stored sample, in order, and the events of the session.
    therapist.closed.wait(5.0)
    patient.closed.wait(5.0)
    assert therapist.close_code == 1000 and patient.close_code == 1000
    for v in (therapist, patient):
        ticks = [m["tick"] for m in v.of_type("telemetry")]
        assert len(ticks) == summary["telemetry_samples"]
        assert all(b - a == 50 for a, b in zip(ticks, ticks[1:], strict=False))  # 20 Hz frames
        assert not v.of_type("dropped")
        states = [m["state"] for m in v.of_type("event") if m["kind"] == "state"]
        assert states[-1] == "completed"
        assert sum(m["kind"] == "repetition" for m in v.of_type("event")) == 4
    with clinic.http() as c:
        window = c.get(f"/api/v1/patients/{clinic.patient_id}/sessions/{sid}/telemetry",
                       params={"from_s": 0.0, "to_s": 120.0}).json()  # fmt: skip
    assert len(window["t_s"]) == summary["telemetry_samples"]
    assert max(r[0] for r in window["stroke_mm"]) == pytest.approx(35.0, abs=1.0)


def test_emergency_stop_by_the_patient_stops_the_fingers_at_once(clinic, calibrated):
    sid = clinic.schedule(ramp(reps=20, sets=1))
    therapist = clinic.viewer(sid, "therapist")
    clinic.start(sid)
    therapist.wait_for(lambda m: m["type"] == "telemetry" and m["t_s"] > 1.0, 20.0)
    deadline = time.monotonic() + 5.0
    while abs(clinic.plant.state(0).v) < 5.0 and time.monotonic() < deadline:
        time.sleep(0.005)
    assert abs(clinic.plant.state(0).v) >= 5.0  # the rod is moving (mm/s)
    with clinic.http("patient") as c:
        r = c.post(f"/api/v1/patients/{clinic.patient_id}/sessions/{sid}/estop")
    assert r.status_code == 200, r.text
    assert r.json()["device_acknowledged"] is True, r.json()
    time.sleep(0.05)
    stopped = clinic.plant.state(0)
    assert stopped.v == 0.0, stopped
    time.sleep(0.5)
    assert clinic.plant.state(0).l_x == pytest.approx(stopped.l_x, abs=0.01), stopped
    raw = clinic.twin.raw(0)
    assert (raw.fault, raw.mode, raw.pwm) == (FaultCode.ESTOP, Mode.IDLE, 0.0), raw
    end = therapist.wait_for(lambda m: m["type"] == "event" and m["state"] == "aborted", 10.0)
    assert "emergency stop by patient" in end["message"]
    kinds = [m["kind"] for m in therapist.of_type("event")]
    assert "estop" in kinds
    with clinic.http() as c:
        s = c.get(f"/api/v1/patients/{clinic.patient_id}/sessions/{sid}").json()
        summary = c.get(f"/api/v1/patients/{clinic.patient_id}/sessions/{sid}/summary").json()
    assert s["state"] == "aborted" and s["abort_reason"].startswith("emergency stop by patient")
    assert summary["estop_count"] == 1


def test_a_viewer_can_emergency_stop_over_its_stream(clinic, calibrated):
    sid = clinic.schedule(ramp(reps=20, sets=1))
    v = clinic.viewer(sid, "therapist")
    clinic.start(sid)
    v.wait_for(lambda m: m["type"] == "telemetry" and m["t_s"] > 1.0, 20.0)
    v.send({"type": "estop"})
    result = v.wait_for(lambda m: m["type"] == "estop_result", 10.0)
    assert result["device_acknowledged"] is True
    v.wait_for(lambda m: m["type"] == "event" and m["state"] == "aborted", 10.0)
    assert clinic.twin.raw(0).fault == FaultCode.ESTOP


def test_a_viewer_that_never_reads_slows_neither_the_session_nor_other_viewers(clinic, calibrated):
    sid = clinic.schedule(ramp(reps=50, sets=1))
    fast = clinic.viewer(sid, "therapist")
    path = f"/api/v1/patients/{clinic.patient_id}/sessions/{sid}/stream"
    stalled = stalled_viewer(clinic.srv.port, path, clinic.tokens["patient"])
    try:
        clinic.start(sid)
        live_url = f"/api/v1/patients/{clinic.patient_id}/sessions/{sid}/live"
        deadline = time.monotonic() + 18.0
        with clinic.http() as c:
            while time.monotonic() < deadline:
                live = c.get(live_url).json()
                slow = [v for v in live["viewers"] if v["viewer_id"] != fast.messages[0]
                        ["viewer_id"]]  # fmt: skip
                if slow and slow[0]["dropped"] > 20:
                    break
                time.sleep(0.25)
            assert slow and slow[0]["dropped"] > 20, live
            assert slow[0]["queued"] <= 40 + 1  # its bounded queue, plus its events
            r = c.post(f"/api/v1/patients/{clinic.patient_id}/sessions/{sid}/cancel",
                       json={"reason": "test over"})  # fmt: skip
            assert r.status_code == 200 and r.json()["state"] == "aborted", r.text
        fast.wait_for(lambda m: m["type"] == "event" and m["state"] == "aborted", 10.0)
        fast.closed.wait(5.0)
        ticks = [m["tick"] for m in fast.of_type("telemetry")]
        with clinic.http() as c:
            summary = c.get(f"/api/v1/patients/{clinic.patient_id}/sessions/{sid}/summary").json()
        # The control path kept every sample and the fast viewer got them all, in order.
        assert len(ticks) == summary["telemetry_samples"] > 100
        assert all(b - a == 50 for a, b in zip(ticks, ticks[1:], strict=False))
        assert not fast.of_type("dropped")
    finally:
        stalled.close()


def test_the_device_emergency_stop_also_stops_a_calibration_in_progress(clinic, calibrated):
    base = f"/api/v1/patients/{clinic.patient_id}"
    with clinic.http() as c:
        (m, *_) = c.get(f"{base}/finger-measurements").json()["items"]
        run = c.post(f"{base}/calibration-runs", json={
            "finger": "index", "device_id": clinic.device_id, "measurement_id": m["id"],
            "calibration_stroke_mm": 12.0, "c2_stop_mm": CAL_PIN_MM})  # fmt: skip
        assert run.status_code == 201, run.text
        r = c.post(f"/api/v1/devices/{clinic.device_id}/estop")
        assert r.status_code == 200, r.text
        out = r.json()
        assert out["device_acknowledged"] is True and out["connected"] is True
        assert out["calibration_run_id"] == run.json()["run_id"] and out["session_id"] is None
        assert clinic.twin.raw(0).fault == FaultCode.ESTOP
        gone = c.post(f"{base}/calibration-runs/{run.json()['run_id']}/capture", json={})
        assert gone.status_code == 404
        with clinic.http("patient") as pc:  # a patient stops their own session, not a device
            assert pc.post(f"/api/v1/devices/{clinic.device_id}/estop").status_code == 403
