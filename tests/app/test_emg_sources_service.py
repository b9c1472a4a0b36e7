"""EMG-mirrored sessions in the service on each EMG source the service can be configured with
(``EXOHAND_EMG_SOURCE``): a recorded ``.exoemg`` file (``replay:PATH``), a live Lab
Streaming Layer stream (``lsl:NAME``, a real pylsl outlet in this process) and the Myo
armband (``myo``: needs its Bluetooth dongle, absent here).

The recorded and streamed EMG is the synthetic forearm's (``device.emg.sources.synthetic``)
with a known schedule: the index finger flexed first, the middle finger later, never both.
The checks read the session's stored telemetry through the API: each finger closes while
its own muscle is active and stays open while the other one is (the fingers follow the EMG,
not merely a session that ran). A source that cannot serve (no dongle, no stream, a stream
whose channels do not match the calibration) refuses the start with a typed problem; the
session stays scheduled and the fingers stay IDLE.
"""

from __future__ import annotations

import itertools
import threading
import time
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pylsl
import pytest
from fastapi.testclient import TestClient

from app.db.enums import Role
from app.db.models import User
from app.main import create_app
from device.contract import Mode
from device.emg.calibration import FINGERS, calibrate
from device.emg.pipeline import envelope_of
from device.emg.recording import RecordingWriter
from device.emg.sources.synthetic import Flexion, SyntheticConfig, calibration_trials, generate
from device.emg.stream import EmgChunk
from tests.app.conftest import PASSWORD, settings_for

_n = itertools.count()
CAP_MM = 12.0  # the protocol's stroke cap: at the mapper's 5 mm/s a finger closes in 2.4 s
LIMITS = {"stroke_min_mm": 0.0, "stroke_max_mm": 30.0, "mcp_min_deg": 0.0, "mcp_max_deg": 80.0,
          "pip_min_deg": 0.0, "pip_max_deg": 90.0, "force_max_n": 15.0}  # fmt: skip
LENGTHS = {"index": (50.0, 30.0), "middle": (59.96, 26.33)}  # design hands, mm
CONFIG = SyntheticConfig()  # the patient's forearm: calibration and exercise alike
# index flexed 1.0 .. 4.1 s, middle 7.5 .. 10.6 s (0.3 s ramps), session time
SCHEDULE = [Flexion("index", 1.0, 2.5), Flexion("middle", 7.5, 2.5)]
SIGNAL_S = 14.0
SESSION_S = 13.0


@dataclass
class Service:
    client: TestClient
    app: object
    h: dict[str, str]
    base: str
    calibration_id: int

    def device(self, url: str) -> int:
        admin = {"Authorization": f"Bearer {login(self.client, 'admin')}"}
        r = self.client.post("/api/v1/devices", headers=admin, json={
            "serial": f"EMG-{next(_n)}", "fingers_fitted": ["index", "middle", "ring", "little"],
            "connection_url": url})  # fmt: skip
        assert r.status_code == 201, r.text
        return int(r.json()["id"])

    def session(self, device_id: int) -> int:
        protocol = {"kind": "emg_mirrored", "emg_calibration_id": self.calibration_id,
                    "gain": 1.0, "fingers": ["index", "middle"], "duration_s": SESSION_S,
                    "max_stroke_mm": CAP_MM}  # fmt: skip
        rx = self.client.post(f"{self.base}/prescriptions", headers=self.h,
                              json={"name": "mirror", "protocol": protocol})  # fmt: skip
        assert rx.status_code == 201, rx.text
        s = self.client.post(f"{self.base}/sessions", headers=self.h,
                             json={"prescription_id": rx.json()["id"], "device_id": device_id})
        assert s.status_code == 201, s.text  # fmt: skip
        return int(s.json()["id"])

    def start(self, sid: int):  # noqa: ANN201 - the response
        return self.client.post(f"{self.base}/sessions/{sid}/start", headers=self.h, json={})

    def get(self, sid: int) -> dict:
        return self.client.get(f"{self.base}/sessions/{sid}", headers=self.h).json()

    def wait_end(self, sid: int, timeout_s: float = 60.0) -> dict:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            s = self.get(sid)
            if s["state"] in ("completed", "aborted"):
                return s
            time.sleep(0.1)
        raise TimeoutError(f"session {sid} did not end")

    def strokes(self, sid: int) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Session time (s) and measured stroke (mm) per finger, from stored telemetry."""
        r = self.client.get(f"{self.base}/sessions/{sid}/telemetry", headers=self.h,
                            params={"from_s": 0.0, "to_s": 60.0})  # fmt: skip
        assert r.status_code == 200, r.text
        w = r.json()
        x = np.asarray(w["stroke_mm"])
        return np.asarray(w["t_s"]), {f: x[:, k] for k, f in enumerate(w["fingers"])}


def login(client: TestClient, who: str) -> str:
    r = client.post("/api/v1/auth/login", json={"email": f"{who}@emg.test", "password": PASSWORD})
    assert r.status_code == 200, r.text
    return str(r.json()["access_token"])


def patient_calibration() -> dict:
    """The patient's EMG calibration from the synthetic forearm's calibration trials."""
    trials = calibration_trials(CONFIG)
    env = {k: envelope_of(v.recording)[0] for k, v in trials.items()}
    cal = calibrate(env["rest"], {f: env[f] for f in FINGERS}, CONFIG.nominal_rate_hz)
    return {"channel_count": cal.channels, "data": cal.to_dict(), "quality_score": cal.quality}


@contextmanager
def service(tmp_path: Path, emg_source: str) -> Iterator[Service]:
    """The service configured with ``emg_source``; a patient whose index and middle fingers
    are measured, limited and EMG-calibrated."""
    app = create_app(settings_for(f"sqlite:///{tmp_path / 'emg.db'}", emg_source=emg_source))
    with TestClient(app) as client:
        with app.state.session_factory() as db:
            for key, role in (("admin", Role.ADMIN), ("therapist", Role.THERAPIST)):
                db.add(User(email=f"{key}@emg.test", full_name=key, role=role,
                            password_hash=app.state.hasher.hash(PASSWORD)))  # fmt: skip
            db.commit()
        h = {"Authorization": f"Bearer {login(client, 'therapist')}"}
        p = client.post("/api/v1/patients", headers=h,
                        json={"identifier": f"EMG-{next(_n)}", "affected_hand": "left"})
        assert p.status_code == 201, p.text  # fmt: skip
        base = f"/api/v1/patients/{p.json()['id']}"
        for finger, (proximal, middle) in LENGTHS.items():
            r = client.put(f"{base}/limits/{finger}", headers=h, json=LIMITS)
            assert r.status_code == 200, r.text
            r = client.post(f"{base}/finger-measurements", headers=h, json={
                "finger": finger, "proximal_mm": proximal, "middle_mm": middle})  # fmt: skip
            assert r.status_code == 201, r.text
        r = client.post(f"{base}/emg-calibrations", headers=h, json=patient_calibration())
        assert r.status_code == 201, r.text
        yield Service(client, app, h, base, int(r.json()["id"]))


def exercise_signal(seed: int = 7) -> np.ndarray:
    """The exercise's EMG (n, 8) at 200 Hz: :data:`SCHEDULE` on the patient's forearm."""
    cfg = SyntheticConfig(seed=seed)
    return generate(cfg, SCHEDULE, SIGNAL_S).recording.samples


def assert_fingers_follow_the_emg(t: np.ndarray, stroke: dict[str, np.ndarray]) -> None:
    """Each finger closes (past 2/3 of the cap) while its own muscle is active, while the
    other stays open, in the recorded order; both are open at rest before and between."""
    index, middle = stroke["index"], stroke["middle"]
    trace = " ".join(f"{a:.1f}:{b:.1f}/{c:.1f}" for a, b, c in zip(t[::5], index[::5],
                                                                  middle[::5], strict=True))
    print("t:index/middle", trace)
    assert len(t) > 15 * SESSION_S, f"{len(t)} telemetry samples for {SESSION_S} s"
    k_i, k_m = int(np.argmax(index)), int(np.argmax(middle))
    assert index[k_i] > 2 / 3 * CAP_MM and middle[k_m] > 2 / 3 * CAP_MM, (
        index[k_i], middle[k_m])  # fmt: skip
    assert index[k_i] <= CAP_MM + 0.5 and middle[k_m] <= CAP_MM + 0.5  # the cap holds
    # each peak inside its own muscle's activity (plus the 5 mm/s closing and start-up lag)
    assert 1.0 < t[k_i] < 4.1 + 1.5, t[k_i]
    assert 7.5 < t[k_m] < 10.6 + 1.5, t[k_m]
    assert middle[k_i] < 2.0 and index[k_m] < 2.0, (middle[k_i], index[k_m])
    rest = t < 0.9
    assert rest.any() and index[rest].max() < 2.0 and middle[rest].max() < 2.0
    between = (t > 7.0) & (t < 7.6)  # the index re-opened (5 mm/s), the middle not yet closing
    assert between.any() and index[between].max() < 3.0 and middle[between].max() < 2.0


def test_a_replayed_recording_drives_each_finger_when_its_muscle_fired(tmp_path):
    path = tmp_path / "forearm.exoemg"
    x = exercise_signal()
    writer = RecordingWriter(path, channels=x.shape[1], nominal_rate_hz=200.0,
                             source={"synthetic": "tests"})  # fmt: skip
    stamps = np.arange(len(x)) / 200.0
    for i in range(0, len(x), 20):
        writer.emg(EmgChunk(x[i : i + 20], stamps[i : i + 20], x.shape[1], 200.0))
    writer.close()
    with service(tmp_path, f"replay:{path}") as svc:
        sid = svc.session(svc.device(f"sim://emg-replay-{next(_n)}?rate=4"))
        r = svc.start(sid)
        assert r.status_code == 200, r.text
        s = svc.wait_end(sid)
        assert s["state"] == "completed", s["abort_reason"]
        assert_fingers_follow_the_emg(*svc.strokes(sid))


class Outlet:
    """A real LSL outlet (8 channels, 200 Hz) that streams rest noise in real time once the
    session's inlet has connected, :func:`exercise_signal` from :meth:`go` on (call it when
    the session has started: the service opens its inlet before the session's clock starts,
    a setup time that varies with the machine's load), then rest noise until stopped."""

    def __init__(self, name: str, channels: int = 8) -> None:
        info = pylsl.StreamInfo(name, "EMG", channels, 200.0, pylsl.cf_float32, name)
        self.outlet = pylsl.StreamOutlet(info)
        x = exercise_signal()
        self.x = x[:, :channels]
        self.stop = threading.Event()
        self.pushed = 0  # samples, rest before go() included
        self.exercise_from: int | None = None  # the sample index go() started the exercise at
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def go(self) -> None:
        """Start the exercise's schedule now (session time 0 of :data:`SCHEDULE`)."""
        self.exercise_from = self.pushed

    def exercise_samples(self) -> int:
        return 0 if self.exercise_from is None else self.pushed - self.exercise_from

    def _run(self) -> None:
        while not self.outlet.have_consumers():
            if self.stop.wait(0.005):
                return
        t0 = pylsl.local_clock()
        rest = self.x[: int(0.9 * 200)]
        while not self.stop.is_set():
            due = int((pylsl.local_clock() - t0) * 200.0)
            while self.pushed < due:
                k = self.pushed
                start = self.exercise_from
                j = k - start if start is not None else -1
                row = self.x[j] if 0 <= j < len(self.x) else rest[k % len(rest)]
                self.outlet.push_sample(row.astype(np.float32).tolist(), t0 + k / 200.0)
                self.pushed += 1
            time.sleep(0.01)

    def close(self) -> None:
        self.stop.set()
        self.thread.join(5.0)
        del self.outlet


def test_a_live_lsl_stream_drives_each_finger_when_its_muscle_fires(tmp_path):
    name = f"exohand-test-emg-{uuid.uuid4().hex[:8]}"
    outlet = Outlet(name)
    try:
        with service(tmp_path, f"lsl:{name}") as svc:
            sid = svc.session(svc.device("emulator://"))  # the real-time board, real clock
            r = svc.start(sid)
            assert r.status_code == 200, r.text
            outlet.go()  # the patient starts the exercise when the session has started
            s = svc.wait_end(sid)
            assert s["state"] == "completed", s["abort_reason"]
            # the session read the stream live
            assert outlet.exercise_samples() >= 200 * SESSION_S * 0.9
            assert_fingers_follow_the_emg(*svc.strokes(sid))
    finally:
        outlet.close()


def assert_refused_and_safe(svc: Service, sid: int, device_id: int, response,
                            error_type: str, words: tuple[str, ...]) -> None:  # fmt: skip
    """The start was refused with a typed, explained problem; nothing started or moves."""
    assert response.status_code == 503, response.text
    problem = response.json()
    assert problem["type"].endswith("emg-source-unavailable")
    assert problem["errors"][0]["type"] == f"emg.{error_type}", problem
    assert problem["errors"][0]["field"] == "service.emg_source"
    for word in words:
        assert word in problem["detail"], problem["detail"]
    s = svc.get(sid)
    assert s["state"] == "scheduled" and s["started_at"] is None, s
    events = svc.client.get(f"{svc.base}/sessions/{sid}/events", headers=svc.h).json()
    assert not [e for e in events["items"] if e["kind"] == "state"], events
    conn = svc.app.state.sessions.hub.connection(device_id)
    assert conn is not None and conn.holder is None  # released for the next session
    sample = conn.device.latest()
    assert sample is not None
    assert all(f.raw.mode is Mode.IDLE for f in sample.fingers[:2]), sample.fingers[:2]
    assert svc.app.state.sessions.live_ids() == []


def test_without_the_myo_dongle_the_session_is_refused_and_the_device_stays_idle(tmp_path):
    with service(tmp_path, "myo") as svc:
        device_id = svc.device(f"sim://emg-myo-{next(_n)}?rate=1")
        sid = svc.session(device_id)
        r = svc.start(sid)
        assert_refused_and_safe(svc, sid, device_id, r, "DongleNotFoundError",
                                ("'myo'", "dongle", "2458:0001"))  # fmt: skip


def test_an_absent_lsl_stream_refuses_the_session(tmp_path):
    with service(tmp_path, f"lsl:exohand-test-absent-{uuid.uuid4().hex[:8]}") as svc:
        device_id = svc.device(f"sim://emg-nolsl-{next(_n)}?rate=1")
        sid = svc.session(device_id)
        r = svc.start(sid)
        assert_refused_and_safe(svc, sid, device_id, r, "StreamNotFoundError",
                                ("no LSL stream", "exohand-test-absent"))  # fmt: skip


def test_a_stream_whose_channels_do_not_match_the_calibration_is_refused(tmp_path):
    name = f"exohand-test-emg4-{uuid.uuid4().hex[:8]}"
    outlet = Outlet(name, channels=4)
    try:
        with service(tmp_path, f"lsl:{name}") as svc:
            device_id = svc.device(f"sim://emg-lsl4-{next(_n)}?rate=1")
            sid = svc.session(device_id)
            r = svc.start(sid)
            assert_refused_and_safe(svc, sid, device_id, r, "EmgSourceError",
                                    ("4 channels", "calibration was made with 8"))  # fmt: skip
    finally:
        outlet.close()


@pytest.mark.parametrize("content", [None, b"not a recording"])
def test_a_missing_or_malformed_recording_refuses_the_session(tmp_path, content):
    path = tmp_path / "broken.exoemg"
    if content is not None:
        path.write_bytes(content)
    with service(tmp_path, f"replay:{path}") as svc:
        device_id = svc.device(f"sim://emg-badfile-{next(_n)}?rate=1")
        sid = svc.session(device_id)
        r = svc.start(sid)
        assert_refused_and_safe(svc, sid, device_id, r, "MalformedRecordingError",
                                (str(path),))  # fmt: skip
