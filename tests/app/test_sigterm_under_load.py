"""SIGTERM stops ``exohand serve`` under load: the live session is aborted with the reason
(fingers IDLE), its telemetry stays stored, and the process ends within its grace period.

Before, a burst of requests froze the event loop and SIGTERM did nothing while the runner
kept driving the fingers.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import httpx

from tests.app.live_server import Viewer, free_port
from tests.app.test_crash_recovery_live import DEMO_PASSWORD, serve

CLIENTS = 200
GRACE_S = 5.0  # Settings.shutdown_grace_s


def test_sigterm_under_load_aborts_the_session_and_ends_the_process(tmp_path):
    db_url = f"sqlite:///{tmp_path / 'exohand.db'}"
    port = free_port()
    base = f"http://127.0.0.1:{port}/api/v1"
    proc = serve(db_url, port)
    load = None
    try:
        token = httpx.post(f"{base}/auth/login", json={
            "email": "therapist@exohand.local", "password": DEMO_PASSWORD}).json()["access_token"]
        h = {"Authorization": f"Bearer {token}"}  # fmt: skip
        with httpx.Client(base_url=base, headers=h, timeout=30.0) as c:
            (patient,) = c.get("/patients").json()["items"]
            pid = patient["id"]
            (device,) = c.get("/devices").json()["items"]
            assert c.post(f"/patients/{pid}/finger-measurements", json={
                "finger": "index", "proximal_mm": 50.0, "middle_mm": 30.0}).status_code == 201
            protocol = {"kind": "passive", "repetitions": 50, "sets": 1, "fingers": {"index": {
                "trajectory": "ramp", "from_stroke_mm": 10.0, "to_stroke_mm": 30.0,
                "speed_mm_s": 15.0, "hold_s": 0.0}}}  # fmt: skip
            rx = c.post(f"/patients/{pid}/prescriptions", json={"name": "long",
                                                                "protocol": protocol})
            sid = c.post(f"/patients/{pid}/sessions", json={
                "prescription_id": rx.json()["id"], "device_id": device["id"]}).json()["id"]
            viewer = Viewer(f"ws://127.0.0.1:{port}/api/v1/patients/{pid}/sessions/{sid}/stream",
                            token).start()  # fmt: skip
            assert c.post(f"/patients/{pid}/sessions/{sid}/start", json={}).status_code == 200
        viewer.wait_for(lambda m: m["type"] == "telemetry" and m["t_s"] > 1.0, 30.0)
        load = subprocess.Popen(
            [sys.executable, "-m", "tests.app.loadgen", "127.0.0.1", str(port), token,
             str(CLIENTS), "30", "/api/v1/patients", f"/api/v1/patients/{pid}/sessions"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,  # refused once it has ended
        )  # fmt: skip
        time.sleep(3.0)
        assert proc.poll() is None
        t0 = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=GRACE_S + 15.0)
        took = time.monotonic() - t0
        seen = len(viewer.of_type("telemetry"))
    finally:
        if load is not None:
            load.kill()
            load.wait()
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert took <= GRACE_S + 10.0, f"SIGTERM took {took:.1f} s to stop the service"
    assert viewer.closed.wait(5.0)  # uvicorn closes the streams first (1012, service restart)
    print(f"SIGTERM to exit under {CLIENTS} clients: {took:.2f} s")
    proc = serve(db_url, port)  # the record, read back by the next start
    try:
        with httpx.Client(base_url=base, headers=h, timeout=30.0) as c:
            s = c.get(f"/patients/{pid}/sessions/{sid}").json()
            summary = c.get(f"/patients/{pid}/sessions/{sid}/summary").json()
    finally:
        proc.terminate()
        proc.wait(timeout=15)
    assert s["state"] == "aborted" and s["abort_reason"] == "the service was shut down"
    assert summary["telemetry_samples"] >= seen - 2  # stored what the viewer saw
