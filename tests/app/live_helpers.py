"""Live sessions for the service tests: a simulated-time device paced to real time.

(Paced at 4x, a start took 0.6 s of test time instead of 2.3 s, but twice in about 300
runs a calibration hold at 4x saw no telemetry frame at all within 0.7 s of simulated time;
not explained yet, so the tests stay at 1x.)"""

from __future__ import annotations

import itertools

from app.calibration.procedure import condition_for
from app.db.enums import SessionState
from app.db.models import Device, FingerMeasurement, TherapySession, User
from app.sessions.runner import Request
from device.geometry import load_finger
from tests.app.conftest import World
from tests.app.factories import ramp_protocol

_names = itertools.count()
SIM_RATE = 1
# Long enough that a session started for a test is still running when the request arrives.
LONG_RAMP = {**ramp_protocol(10.0, 30.0), "repetitions": 50}


def sim_device(w: World, fingers: tuple[str, ...] = ("index", "middle", "ring", "little")) -> int:
    """A device record on its own in-process simulated-time emulator, paced to real time."""
    n = next(_names)
    with w.db() as db:
        d = Device(
            serial=f"SIM-{n}",
            fingers_fitted=list(fingers),
            connection_url=f"sim://live-helper-{n}?rate={SIM_RATE}",
        )
        db.add(d)
        db.commit()
        return d.id


def live_session(w: World, state: SessionState | None, patient_id: int | None = None) -> int:
    """A session on a fresh emulated device: scheduled (None), running or paused."""
    pid = patient_id or w.patient_id
    device_id = sim_device(w)
    with w.db() as db:
        db.add(FingerMeasurement(patient_id=pid, finger="index", proximal_mm=50.0, middle_mm=30.0))
        s = TherapySession(patient_id=pid, protocol=LONG_RAMP, device_id=device_id)
        db.add(s)
        db.commit()
        if state is None:
            return s.id
        admin = db.query(User).filter(User.role == "admin").first()
        w.app.state.sessions.start(db, s, admin.id, None)
        sid = s.id
    if state is SessionState.PAUSED:
        w.app.state.sessions.request(sid, Request("pause", None))
    return sid


def end_live_session(w: World, session_id: int) -> None:
    """Abort ``session_id`` if it is still live and wait until its runner has finished."""
    runner = w.app.state.sessions.runner(session_id)
    if runner is None:
        return
    runner.request(Request("abort", None, "test cleanup"))
    runner.ended.wait(10.0)


def calibration_run(w: World, stroke_mm: float = 6.0) -> int:
    """A device calibration in progress (the finger held at ``stroke_mm``) on a new device."""
    device_id = sim_device(w)
    with w.db() as db:
        m = FingerMeasurement(patient_id=w.patient_id, finger="index", proximal_mm=50.0,
                              middle_mm=30.0)  # fmt: skip
        db.add(m)
        db.commit()
        device = db.get(Device, device_id)
        geom = load_finger("index")
        cond = condition_for(geom, 50.0, stroke_mm, None)
        run = w.app.state.calibration_runs.begin(
            w.patient_id, "index", device, cond, 30.0, 50.0, m.id
        )
        return run.id


def end_calibration_run(w: World, run_id: int) -> None:
    runs = w.app.state.calibration_runs
    run = runs.get(run_id)
    if run is not None:
        runs.end(run)
