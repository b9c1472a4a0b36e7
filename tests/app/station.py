"""A clinic station for the load and safety tests: the service on a TCP port (uvicorn in a
thread), a therapist, an admin and a patient account, a patient with index-finger limits and
lengths, and real-time emulated boards (``emulator://``) added on demand.

Everything is reached through HTTP and WebSockets; the tests read the driver's telemetry
directly (:meth:`Station.watch`) for the truth of what the board did and when.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import httpx

from app.db.enums import Role
from app.db.models import User
from app.main import create_app
from device.interface import Device, HostSample
from tests.app.conftest import PASSWORD, settings_for
from tests.app.live_server import ServerThread, Viewer, login

LIMITS = {"stroke_min_mm": 0.0, "stroke_max_mm": 40.0, "mcp_min_deg": 0.0, "mcp_max_deg": 80.0,
          "pip_min_deg": 0.0, "pip_max_deg": 90.0, "force_max_n": 15.0}  # fmt: skip


def ramp(reps: int = 100, lo: float = 5.0, hi: float = 30.0, speed: float = 20.0) -> dict:
    """A passive index ramp that keeps the finger moving (PWM rarely 0) for a long time."""
    return {"kind": "passive", "repetitions": reps, "sets": 1, "fingers": {"index": {
        "trajectory": "ramp", "from_stroke_mm": lo, "to_stroke_mm": hi, "speed_mm_s": speed,
        "hold_s": 0.0}}}  # fmt: skip


@dataclass
class Watch:
    """Every telemetry frame of a device as the driver decoded it, with arrival times
    (``time.monotonic``)."""

    samples: list[tuple[float, HostSample]] = field(default_factory=list)

    def add(self, sample: HostSample) -> None:
        self.samples.append((time.monotonic(), sample))

    def first_safe_after(self, t0: float, channel: int = 0, timeout_s: float = 3.0) -> float:
        """Seconds from ``t0`` to the first frame at or after ``t0`` with ``channel`` at PWM 0
        and a latched fault (the board stopped it); raises if none came in ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for t, s in list(self.samples):
                raw = s.fingers[channel].raw
                if t >= t0 and raw.pwm == 0.0 and int(raw.fault) != 0:
                    return t - t0
            time.sleep(0.005)
        raise TimeoutError(f"the finger was not stopped within {timeout_s} s")


@dataclass
class Station:
    srv: ServerThread
    tokens: dict[str, str]
    patient_id: int

    @property
    def app(self) -> Any:
        return self.srv.app

    def http(self, who: str = "therapist", timeout_s: float = 30.0) -> httpx.Client:
        c = self.srv.client(self.tokens[who])
        c.timeout = httpx.Timeout(timeout_s)
        return c

    @property
    def base(self) -> str:
        return f"/api/v1/patients/{self.patient_id}"

    def add_device(self, serial: str) -> int:
        with self.http("admin") as c:
            r = c.post("/api/v1/devices", json={
                "serial": serial, "fingers_fitted": ["index", "middle", "ring", "little"],
                "connection_url": "emulator://"})  # fmt: skip
        assert r.status_code == 201, r.text
        return int(r.json()["id"])

    def schedule(self, device_id: int, protocol: dict | None = None) -> int:
        with self.http() as c:
            rx = c.post(f"{self.base}/prescriptions",
                        json={"name": "rx", "protocol": protocol or ramp()})  # fmt: skip
            assert rx.status_code == 201, rx.text
            s = c.post(f"{self.base}/sessions",
                       json={"prescription_id": rx.json()["id"], "device_id": device_id})
            assert s.status_code == 201, s.text  # fmt: skip
        return int(s.json()["id"])

    def start(self, session_id: int) -> None:
        with self.http() as c:
            r = c.post(f"{self.base}/sessions/{session_id}/start", json={})
        assert r.status_code == 200, r.text

    def live(self, device_id: int, protocol: dict | None = None) -> int:
        """A running session on ``device_id``, its finger moving."""
        sid = self.schedule(device_id, protocol)
        self.start(sid)
        return sid

    def device(self, device_id: int) -> Device:
        conn = self.app.state.sessions.hub.connection(device_id)
        assert conn is not None, f"device {device_id} is not connected"
        return conn.device

    def watch(self, device_id: int) -> Watch:
        w = Watch()
        self.device(device_id).subscribe(w.add)
        return w

    def viewer(self, session_id: int, who: str = "therapist") -> Viewer:
        v = Viewer(self.srv.ws_url(self.patient_id, session_id), self.tokens[who]).start()
        v.wait_for(lambda m: m["type"] == "hello", 10.0)
        return v

    def session(self, session_id: int) -> dict:
        with self.http() as c:
            return c.get(f"{self.base}/sessions/{session_id}").json()

    def wait_end(self, session_id: int, timeout_s: float = 10.0) -> dict:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            s = self.session(session_id)
            if s["state"] in ("completed", "aborted"):
                return s
            time.sleep(0.05)
        raise TimeoutError(f"session {session_id} did not end")

    def end(self, session_id: int) -> None:
        """Abort ``session_id`` if it is still live (its device free again)."""
        runner = self.app.state.sessions.runner(session_id)
        if runner is not None:
            with self.http() as c:
                c.post(f"{self.base}/sessions/{session_id}/estop")
            runner.ended.wait(10.0)
        self.wait_end(session_id)  # recorded: its telemetry is stored before its end


@contextmanager
def open_station(database_url: str, **settings: Any) -> Iterator[Station]:
    app = create_app(settings_for(database_url, warm_emulator=False, **settings))
    with ServerThread(app) as srv:
        with app.state.session_factory() as db:
            for key, role in (("admin", Role.ADMIN), ("therapist", Role.THERAPIST),
                              ("patient", Role.PATIENT)):  # fmt: skip
                if db.query(User).filter(User.email == f"{key}@station.test").first() is None:
                    db.add(User(email=f"{key}@station.test", full_name=key, role=role,
                                password_hash=app.state.hasher.hash(PASSWORD)))  # fmt: skip
            db.commit()
        tokens = {k: login(srv.base, f"{k}@station.test", PASSWORD)
                  for k in ("admin", "therapist", "patient")}  # fmt: skip
        pid = _station_patient(srv, tokens)
        yield Station(srv, tokens, pid)


def _station_patient(srv: ServerThread, tokens: dict[str, str]) -> int:
    """The station's patient (made once per database): index limits and lengths, linked to
    the patient account."""
    with srv.client(tokens["therapist"]) as c:
        found = c.get("/api/v1/patients", params={"q": "STATION-1"}).json()["items"]
        if found:
            return int(found[0]["id"])
        p = c.post("/api/v1/patients", json={"identifier": "STATION-1", "affected_hand": "right"})
        assert p.status_code == 201, p.text
        pid = int(p.json()["id"])
        r = c.put(f"/api/v1/patients/{pid}/limits/index", json=LIMITS)
        assert r.status_code == 200, r.text
        r = c.post(f"/api/v1/patients/{pid}/finger-measurements",
                   json={"finger": "index", "proximal_mm": 50.0, "middle_mm": 30.0})
        assert r.status_code == 201, r.text  # fmt: skip
    with srv.client(tokens["admin"]) as c:
        users = c.get("/api/v1/users", params={"limit": 200}).json()["items"]
        patient_user = next(u for u in users if u["email"] == "patient@station.test")
        r = c.put(f"/api/v1/patients/{pid}/account", json={"user_id": patient_user["id"]})
        assert r.status_code == 200, r.text
    return pid
