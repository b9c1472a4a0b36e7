"""Nothing blocks the event loop: no database call runs on its thread, under load neither.

The service froze under 60 concurrent clients because an ``async`` dependency checked out a
pooled connection on the event loop (30 s pool timeout) while the request threads holding the
pool's connections waited for the loop. Two checks:

* **Audit**: SQLAlchemy events on both engines (the requests' and the recording pool) record
  every statement and every pool checkout made on the loop's thread, while the test walks
  the API a therapist, an admin and a patient use (reads, writes, reports, the live view, the
  e-stops) and then while 60 closed-loop clients (another process) load it. Any is a defect.
* **Blocking calls**: a profile hook on the loop's thread times every call into C code (a
  query, a sleep, a file read, a lock); under that load none may last more than 50 ms. (The
  loop's own wait for events is excluded.) The loop monitor's lateness
  (``app/sessions/liveness.py``) is a coarser view: it also counts the loop waiting for the
  interpreter lock behind the service's other threads, so under load it is held to the
  stall guard's threshold instead (0.2 s: the session must not be stopped), and the live
  session's viewer keeps receiving 20 samples/s.
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
import traceback
from collections.abc import Iterator
from typing import Any

import pytest
from sqlalchemy import event, text

from app.cli import freeze_startup_heap
from tests.app.station import Station, open_station

BLOCKING_MAX_S = 0.05
LOOP_WAITS = frozenset({"run_forever", "run_until_complete", "run", "select", "poll",
                        "control", "_run_once"})  # the loop's own wait for events
LOAD_CLIENTS = 60
LOAD_S = 6.0


class LoopThreadAudit:
    """Every statement and pool checkout made on the event loop's thread."""

    def __init__(self, app: Any) -> None:
        self.app = app
        self.violations: list[str] = []
        got = threading.Event()
        self.loop_thread = 0

        def note() -> None:
            self.loop_thread = threading.get_ident()
            got.set()

        app.state.sessions.loop.call_soon_threadsafe(note)
        assert got.wait(5.0)
        for engine in (app.state.engine, app.state.record_engine):
            event.listen(engine, "before_cursor_execute", self._on_sql)
            event.listen(engine.pool, "checkout", self._on_checkout)
            event.listen(engine.pool, "checkin", self._on_checkin)

    def _record(self, what: str) -> None:
        if threading.get_ident() == self.loop_thread:
            where = "".join(traceback.format_stack(limit=12)[:-2])
            self.violations.append(f"{what}\n{where}")

    def _on_sql(self, _conn, _cursor, statement: str, *_args: Any) -> None:
        self._record(f"SQL on the event loop: {statement[:100]}")

    def _on_checkout(self, *_args: Any) -> None:
        self._record("pool checkout on the event loop")

    def _on_checkin(self, *_args: Any) -> None:
        self._record("pool checkin (a rollback on return) on the event loop")

    def close(self) -> None:
        for engine in (self.app.state.engine, self.app.state.record_engine):
            event.remove(engine, "before_cursor_execute", self._on_sql)
            event.remove(engine.pool, "checkout", self._on_checkout)
            event.remove(engine.pool, "checkin", self._on_checkin)


class BlockingCallProbe:
    """Every call into C code on the loop's thread that lasted more than ``limit_s`` (wall
    time), from a profile hook installed on that thread."""

    def __init__(self, loop: Any, limit_s: float = BLOCKING_MAX_S) -> None:
        self.loop = loop
        self.limit_s = limit_s
        self.slow: list[tuple[str, float]] = []
        self._starts: list[list[Any]] = []  # [start, ran Python code] per open C call
        self._installed = threading.Event()

    def _hook(self, _frame: Any, what: str, arg: Any) -> None:
        if what == "c_call":
            self._starts.append([time.perf_counter(), False])
        elif what == "call" and self._starts:
            self._starts[-1][1] = True  # a C call running Python code (any(), a callback)
        elif what in ("c_return", "c_exception") and self._starts:
            start, ran_python = self._starts.pop()
            took = time.perf_counter() - start
            name = getattr(arg, "__name__", repr(arg))
            if took > self.limit_s and not ran_python and name not in LOOP_WAITS:
                self.slow.append((getattr(arg, "__qualname__", name), took))

    def __enter__(self) -> BlockingCallProbe:
        def install() -> None:
            sys.setprofile(self._hook)
            self._installed.set()

        self.loop.call_soon_threadsafe(install)
        assert self._installed.wait(5.0)
        return self

    def __exit__(self, *exc: object) -> None:
        done = threading.Event()
        self.loop.call_soon_threadsafe(lambda: (sys.setprofile(None), done.set()))
        done.wait(5.0)


@pytest.fixture(scope="module")
def station(database_url: str) -> Iterator[Station]:
    with open_station(database_url) as st:
        yield st


@pytest.fixture
def audit(station: Station) -> Iterator[LoopThreadAudit]:
    a = LoopThreadAudit(station.app)
    yield a
    a.close()


def _walk(station: Station, device_id: int) -> None:
    """The API of a day's work, each answer checked so the calls really ran."""
    sid = station.live(device_id)
    base = station.base
    viewer = station.viewer(sid)
    viewer.wait_for(lambda m: m["type"] == "telemetry", 5.0)
    reads = [
        "/api/v1/health", "/api/v1/auth/me", "/api/v1/patients", base, f"{base}/sessions",
        f"{base}/sessions/{sid}", f"{base}/sessions/{sid}/events",
        f"{base}/sessions/{sid}/live", f"{base}/sessions/{sid}/summary",
        f"{base}/prescriptions", f"{base}/limits", f"{base}/trends",
        f"{base}/reports/sessions.csv", f"{base}/reports/progress",
        f"{base}/finger-measurements",
    ]  # fmt: skip
    for who in ("therapist", "patient"):
        with station.http(who) as c:
            for path in reads + (["/api/v1/devices"] if who == "therapist" else []):
                r = c.get(path)
                assert r.status_code == 200, (who, path, r.status_code, r.text[:200])
    with station.http("admin") as c:
        for path in ("/api/v1/users", "/api/v1/audit-events"):
            assert c.get(path).status_code == 200, path
    with station.http() as c:
        assert c.patch(base, json={"notes": "loop audit"}).status_code == 200
    viewer.send({"type": "estop"})
    viewer.wait_for(lambda m: m["type"] == "estop_result", 5.0)
    station.wait_end(sid)
    sid = station.live(device_id)
    with station.http() as c:
        assert c.post(f"{base}/sessions/{sid}/estop").status_code == 200
    station.wait_end(sid)
    with station.http() as c:
        assert c.post(f"/api/v1/devices/{device_id}/estop").status_code == 200


def test_the_audit_sees_a_database_call_made_on_the_loop(station: Station, audit):
    """The check itself: an ``async`` route that queries is caught."""

    async def bad_route() -> dict:
        with station.app.state.session_factory() as db:
            db.execute(text("SELECT 1"))
        return {}

    station.app.add_api_route("/api/v1/loop-audit-bad-route", bad_route)
    with station.http() as c:
        assert c.get("/api/v1/loop-audit-bad-route").status_code == 200
    assert any("SQL on the event loop" in v for v in audit.violations)
    assert any("pool checkout" in v for v in audit.violations)


def test_no_database_call_runs_on_the_event_loop(station: Station, audit):
    device_id = station.add_device("LOOP-AUDIT")
    _walk(station, device_id)
    assert audit.violations == [], "\n\n".join(audit.violations[:3])


def _load(station: Station, clients: int, seconds: float) -> subprocess.Popen:
    base = station.base
    paths = ["/api/v1/patients", base, f"{base}/sessions", "/api/v1/health"]
    return subprocess.Popen(
        [sys.executable, "-m", "tests.app.loadgen", "127.0.0.1", str(station.srv.port),
         station.tokens["therapist"], str(clients), str(seconds), *paths],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip


def _loaded(station: Station) -> tuple[dict, float, float]:
    """Run the load; its result and the window (wall clock). The heap so far is frozen
    first, as ``exohand serve`` freezes its start-up heap: a full collection of this test
    process's heap stops every thread for 100-200 ms, which would measure pytest."""
    freeze_startup_heap()
    load = _load(station, LOAD_CLIENTS, LOAD_S)
    t0 = time.time()
    out, _ = load.communicate(timeout=LOAD_S + 30.0)
    result = json.loads(out)
    assert result["timeouts"] == 0 and result["answers"] > 100, result
    assert set(result["status"]) <= {"200", "503"}, result
    return result, t0, time.time()


def test_under_load_no_call_blocks_the_loop(station: Station, audit):
    """With the profile hook on (it slows the loop's thread several times over)."""
    device_id = station.add_device("LOOP-BLOCK")
    sid = station.live(device_id)
    viewer = station.viewer(sid)
    viewer.wait_for(lambda m: m["type"] == "telemetry", 5.0)
    with BlockingCallProbe(station.app.state.sessions.loop) as probe:
        _loaded(station)
    station.end(sid)
    assert audit.violations == [], "\n\n".join(audit.violations[:3])
    assert probe.slow == [], f"blocking calls on the event loop: {probe.slow[:5]}"


def test_under_load_the_loop_keeps_up_and_the_session_streams(station: Station):
    device_id = station.add_device("LOOP-LOAD")
    sid = station.live(device_id)
    viewer = station.viewer(sid)
    viewer.wait_for(lambda m: m["type"] == "telemetry", 5.0)
    monitor = station.app.state.sessions.loop_monitor
    time.sleep(0.5)
    monitor.max_lag_s = 0.0
    _, t0, t1 = _loaded(station)
    lag = monitor.max_lag_s
    arrivals = [t for t, m in zip(viewer.arrivals, viewer.messages, strict=False)
                if m["type"] == "telemetry" and t0 + 1.0 <= t < t1 - 1.0]  # fmt: skip
    buckets = [sum(1 for t in arrivals if a <= t < a + 1.0)
               for a in range(int(t0) + 2, int(t1) - 1)]  # fmt: skip
    state = station.session(sid)["state"]
    station.end(sid)
    stall_s = station.app.state.settings.loop_stall_s
    assert lag < stall_s, f"the event loop lagged {lag * 1e3:.0f} ms under load"
    assert state == "running" and station.device(device_id).guard_stops == 0
    assert buckets and min(buckets) >= 19, buckets
