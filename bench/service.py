"""Clinic service benchmark (issue 5): live sessions, API latency, telemetry storage.

* ``max_sessions_p99_under_100ms``: the service runs as its own process (``exohand serve``,
  SQLite); N sessions run at once, each on its own board, each streamed to 2 WebSocket
  viewers in this process. A board is an ``exohand emulator`` process, one per board as
  each board is its own hardware: the DSP twin of the 4-finger product on its 1 kHz
  wall-clock schedule behind a TCP port (``--priority 0``), reached by the service through
  the serial driver at ``socket://127.0.0.1:PORT`` as a real board behind a serial server
  would be; nothing of the boards runs in the service process. The prescription drives all
  four fingers (index, middle, ring, little: a 10 -> 30 mm passive ramp each, inside each
  finger's limits, configured with its design hand's lengths). Delivery latency of a
  telemetry sample: from the driver decoding it (``wall_s`` of the message) to its arrival
  at a viewer, over every message arriving in the window (the same for every viewer, after
  a 2 s warm-up from the sessions' start). The figure is the largest N of the ladder whose
  p99 stays under 100 ms while at least 95 % of the samples due (20 Hz per viewer) arrive:
  fewer mean the sessions no longer kept real time (the ladder stops at the first N
  failing). The boards of a step start before it and stay up (idle boards tick too). The
  CPU used in the window by the service process, by the board processes and by the viewers
  is reported next to the latencies: the boards stand in for hardware that, in a clinic,
  takes nothing from the service machine, yet here they share its cores.
* ``max_sessions_sim_boards``: the same ladder, same prescription, viewers and criterion, in
  the same run, on in-process ``sim://`` boards (``sim://NAME?rate=1``: the DSP twin in
  simulated time paced to real time inside the service process, cheap: no 1 kHz wall-clock
  loop, no process of its own) with no board process running: the capacity of the service
  itself. The CPU share of one core each board process used in the first ladder's windows
  (``board_process_cpu_share``, and its RSS) is printed next to it (3-4 % of a core each on
  the 2-core development machine in session 5: the boards of 20 sessions take ~0.7 core).
* ``api_p99_ms``: open-loop load of 100 requests/s from 16 client threads (half the
  patient list of 50 patients, audited as one entry linking the 50 patients shown, half
  one ended session's summary), each request authenticated and audited, no session
  running (measured first, before the boards of the ladder exist; one board is up); the
  larger of the two endpoints' p99.
* ``session_30min_bytes``: one 30-minute 4-finger session at 20 Hz (36 000 samples)
  written through the session recorder and the service's telemetry writer (0.5 s chunks,
  handed over as fast as they are made: the writer commits what has arrived, many chunks
  per transaction; the number of transactions is printed) into a fresh
  SQLite database; the database file's growth (payload, rows, index). Write throughput in
  chunks/s and samples/s.

Usage: ``python bench/service.py [--quick]``; the last line is JSON.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import os
import queue
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

BENCH_DIR = Path(__file__).resolve().parent
sys.path[:] = (
    [str(BENCH_DIR.parent)]
    + [p for p in sys.path if Path(p or ".").resolve() != BENCH_DIR]
    + [str(BENCH_DIR)]
)
import httpx  # noqa: E402
import numpy as np  # noqa: E402
import websockets  # noqa: E402
from _common import emit, print_table  # noqa: E402

CLIENT_THREADS = 16
LATENCY_TARGET_MS = 100.0
MIN_DELIVERED = 0.95  # of the samples 20 Hz x window x viewers: the boards kept real time
WARM_UP_S = 2.0
PASSWORD = "exohand-demo"
# finger: safe stroke maximum (mm, inside the linkage's travel, docs/device-model.md) and
# the design hand's proximal / middle phalanx lengths (mm) the session is configured with
FINGERS = {
    "index": (45.0, 50.0, 30.0),
    "middle": (35.0, 59.96, 26.33),
    "ring": (40.0, 59.86, 25.65),
    "little": (35.0, 57.46, 18.11),
}
RAMP_MM = (10.0, 30.0)
CLOCK_TICKS = os.sysconf("SC_CLK_TCK")


def die_with_parent() -> None:
    """In a child before exec: SIGTERM when this benchmark dies (even by SIGKILL), so no
    service or board process outlives it (Linux ``PR_SET_PDEATHSIG``)."""
    import ctypes
    import signal

    ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG = 1


def percentile(values: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(values), q)) if values else math.nan


# --- the service process ------------------------------------------------------------------


class Service:
    """``exohand serve`` on a free port: a fresh SQLite database in ``folder``, or the one at
    ``database_url``; the emulator's compilation at start-up only when ``warm_emulator``."""

    def __init__(
        self, folder: str, database_url: str | None = None, *, warm_emulator: bool = False
    ) -> None:
        import socket

        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            self.port = s.getsockname()[1]
        self.base = f"http://127.0.0.1:{self.port}/api/v1"
        env = {**os.environ, "PYTHONUNBUFFERED": "1", "EXOHAND_ARGON2_TIME_COST": "1",
               "EXOHAND_ARGON2_MEMORY_COST_KIB": "8",
               "EXOHAND_WARM_EMULATOR": "true" if warm_emulator else "false"}  # fmt: skip
        self.log_path = Path(folder) / "service.log"
        self._log = open(self.log_path, "w")  # noqa: SIM115 (closed in close())
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "app.entry", "serve", "--port", str(self.port),
             "--database-url", database_url or f"sqlite:///{folder}/service.db",
             "--log-level", "warning"],
            stdout=subprocess.DEVNULL, stderr=self._log, env=env,
            preexec_fn=die_with_parent,
        )  # fmt: skip
        deadline = time.monotonic() + 90.0
        while True:
            try:
                if httpx.get(f"{self.base}/health", timeout=2).status_code == 200:
                    break
            except httpx.TransportError:
                pass
            if time.monotonic() > deadline or self.proc.poll() is not None:
                self.close()
                raise RuntimeError(f"the service did not start:\n{self.log_tail()}")
            time.sleep(0.2)

    def token(self, who: str) -> str:
        r = httpx.post(
            f"{self.base}/auth/login", json={"email": f"{who}@exohand.local", "password": PASSWORD}
        )
        r.raise_for_status()  # fmt: skip
        return str(r.json()["access_token"])

    def log_tail(self, lines: int = 40) -> str:
        """The end of the service's log (warnings and errors), for a failed request."""
        return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-lines:])

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)
        if not self._log.closed:
            self._log.close()


def check(r: httpx.Response, status: int = 200) -> dict:
    if r.status_code != status:
        raise RuntimeError(f"{r.request.method} {r.request.url}: {r.status_code} {r.text}")
    return r.json() if r.content else {}


def cpu_s(pid: int) -> float:
    """CPU time (user + system, s) used so far by process ``pid`` (all its threads)."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rpartition(")")[2].split()
    return (int(fields[11]) + int(fields[12])) / CLOCK_TICKS


def rss_mb(pid: int) -> float:
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return math.nan


class Boards:
    """``exohand emulator`` processes, one per board, each on a free TCP port."""

    def __init__(self) -> None:
        self.procs: list[subprocess.Popen[str]] = []
        self.endpoints: list[str] = []
        self._pending: list[subprocess.Popen[str]] = []

    def spawn(self, n: int) -> None:
        """Start processes for up to ``n`` boards in all (no wait: :meth:`ensure` waits)."""
        for _ in range(n - len(self.endpoints) - len(self._pending)):
            seed = len(self.endpoints) + len(self._pending)
            proc = subprocess.Popen(
                [sys.executable, "-m", "app.entry", "emulator", "--tcp", "127.0.0.1:0",
                 "--seed", str(seed), "--no-control", "--priority", "0"],
                stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"},
                preexec_fn=die_with_parent,
            )  # fmt: skip
            self.procs.append(proc)
            self._pending.append(proc)

    def ensure(self, n: int) -> None:
        """At least ``n`` boards served: start what is missing and wait for every process."""
        self.spawn(n)
        if not self._pending:
            return
        for proc in self._pending:
            assert proc.stdout is not None
            line = proc.stdout.readline()
            if not line:
                raise RuntimeError(f"emulator process {proc.pid} did not start")
            ready = json.loads(line)
            self.endpoints.append(ready["endpoint"])
        self._pending.clear()

    def cpu_s(self) -> float:
        return sum(cpu_s(p.pid) for p in self.procs)

    def rss_mb(self) -> float:
        return sum(rss_mb(p.pid) for p in self.procs)

    def close(self) -> None:
        for p in self.procs:
            p.terminate()
        for p in self.procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()


class Clinic:
    """The demo clinic prepared for the benchmark: limits of the four fingers from 0 mm,
    their measurements, a long 4-finger passive prescription, one device record per board."""

    def __init__(self, svc: Service, boards: Boards) -> None:
        self.svc = svc
        self.boards = boards
        self._serial = 0
        self.token = svc.token("therapist")
        h = {"Authorization": f"Bearer {self.token}"}
        self.http = httpx.Client(base_url=svc.base, headers=h, timeout=60.0)
        self.admin = httpx.Client(
            base_url=svc.base,
            timeout=60.0,
            headers={"Authorization": f"Bearer {svc.token('admin')}"},
        )
        self.pid = check(self.http.get("/patients"))["items"][0]["id"]  # fmt: skip
        for finger, (stroke_max, proximal, middle) in FINGERS.items():
            check(self.http.put(f"/patients/{self.pid}/limits/{finger}", json={
                "stroke_min_mm": 0.0, "stroke_max_mm": stroke_max, "mcp_min_deg": 0.0,
                "mcp_max_deg": 80.0, "pip_min_deg": 0.0, "pip_max_deg": 90.0,
                "force_max_n": 15.0}))  # fmt: skip
            check(self.http.post(f"/patients/{self.pid}/finger-measurements",
                                 json={"finger": finger, "proximal_mm": proximal,
                                       "middle_mm": middle}), 201)  # fmt: skip
        protocol = {"kind": "passive", "repetitions": 500, "sets": 1, "fingers": {f: {
            "trajectory": "ramp", "from_stroke_mm": RAMP_MM[0], "to_stroke_mm": RAMP_MM[1],
            "speed_mm_s": 10.0, "hold_s": 1.0} for f in FINGERS}}  # fmt: skip
        self.rx = check(
            self.http.post(
                f"/patients/{self.pid}/prescriptions", json={"name": "bench", "protocol": protocol}
            ),
            201,
        )["id"]
        self.devices: dict[str, list[int]] = {"process": [], "sim": []}

    def ensure_devices(self, n: int, kind: str = "process") -> None:
        """``n`` boards registered as devices: board processes served (their socket://
        endpoints), or in-process ``sim://`` twins paced to real time (``kind="sim"``)."""
        if kind == "process":
            self.boards.ensure(n)
        devices = self.devices[kind]
        for k in range(len(devices), n):
            url = self.boards.endpoints[k] if kind == "process" else f"sim://bench-{k}?rate=1"
            self._serial += 1
            devices.append(check(self.admin.post("/devices", json={
                "serial": f"BENCH-{self._serial}", "fingers_fitted": list(FINGERS),
                "connection_url": url}), 201)["id"])  # fmt: skip

    def new_boards(self) -> None:
        """Stop every board process; the next process sessions get fresh boards."""
        self.boards.close()
        self.boards = Boards()
        self.devices["process"] = []

    def start_sessions(self, n: int, kind: str = "process") -> list[int]:
        self.ensure_devices(n, kind)
        ids = [
            check(self.http.post(f"/patients/{self.pid}/sessions",
                                 json={"prescription_id": self.rx, "device_id": d}), 201)["id"]
            for d in self.devices[kind][:n]
        ]  # fmt: skip
        with ThreadPoolExecutor(8) as pool:
            list(pool.map(lambda sid: check(self.http.post(
                f"/patients/{self.pid}/sessions/{sid}/start", json={})), ids))  # fmt: skip
        return ids

    def ended_session(self) -> int:
        """One session run to its end on the first device (its summary is stored)."""
        (sid,) = self.start_sessions(1)
        self.end_sessions([sid])
        return sid

    def end_sessions(self, ids: list[int]) -> None:
        """Cancel the sessions and wait until each has ended (stored its summary)."""

        def end(sid: int) -> None:
            base = f"/patients/{self.pid}/sessions/{sid}"
            r = self.http.post(f"{base}/cancel", json={"reason": "bench"})
            deadline = time.monotonic() + 120.0
            while r.status_code != 200 or r.json()["state"] not in ("aborted", "completed"):
                if time.monotonic() > deadline:
                    raise RuntimeError(f"session {sid} did not end: {r.text}")
                time.sleep(0.5)
                r = self.http.get(base)

        with ThreadPoolExecutor(8) as pool:
            list(pool.map(end, ids))

    def ws_url(self, sid: int) -> str:
        return (f"ws://127.0.0.1:{self.svc.port}/api/v1/patients/{self.pid}/sessions/{sid}"
                "/stream")  # fmt: skip


# --- concurrent sessions ----------------------------------------------------------------------


async def watch(
    url: str, token: str, until: float, window_s: float, out: list[float], drops: list[int]
) -> None:
    """Latencies (ms) of the telemetry arriving in the last ``window_s`` before ``until``."""
    async with websockets.connect(url, max_queue=None) as ws:
        await ws.send(json.dumps({"token": token}))
        t_start = until - window_s  # the window is the same for every viewer
        while time.time() < until:
            try:
                raw = await asyncio.wait_for(ws.recv(), timeout=max(0.01, until - time.time()))
            except (TimeoutError, websockets.ConnectionClosed):
                break  # the window is over, or the session ended (reported by the caller)
            now = time.time()
            msg = json.loads(raw)
            if msg["type"] == "telemetry" and now >= t_start:
                out.append(1e3 * (now - msg["wall_s"]))
            elif msg["type"] == "dropped":
                drops.append(msg["count"])


def passed(latencies: list[float], expected: float) -> bool:
    """p99 under the target with at least 95 % of the samples due delivered."""
    return percentile(latencies, 99) < LATENCY_TARGET_MS and len(latencies) >= (
        MIN_DELIVERED * expected
    )


def measure_sessions(
    clinic: Clinic, n: int, window_s: float, next_n: int, kind: str = "process"
) -> dict[str, Any]:
    """One step of the ladder; the boards of the next step start once the window is over."""
    ids = clinic.start_sessions(n, kind)
    latencies: list[float] = []
    drops: list[int] = []
    until = time.time() + window_s + WARM_UP_S
    cpu: dict[str, float] = {}

    async def all_viewers() -> None:
        async def account() -> None:  # CPU of the window (after the warm-up)
            await asyncio.sleep(WARM_UP_S)
            t, svc, boards, me = (time.monotonic(), cpu_s(clinic.svc.proc.pid),
                                  clinic.boards.cpu_s(), time.process_time())  # fmt: skip
            cpu["board_processes"] = len(clinic.boards.procs)
            await asyncio.sleep(max(0.0, until - time.time()))
            wall = time.monotonic() - t
            cpu.update(service=(cpu_s(clinic.svc.proc.pid) - svc) / wall,
                       boards=(clinic.boards.cpu_s() - boards) / wall,
                       viewers=(time.process_time() - me) / wall,
                       load=os.getloadavg()[0])  # fmt: skip

        await asyncio.gather(account(), *(
            watch(clinic.ws_url(sid), clinic.token, until, window_s, latencies, drops)
            for sid in ids for _ in range(2)))  # fmt: skip

    asyncio.run(all_viewers())
    ended = {sid: check(clinic.http.get(f"/patients/{clinic.pid}/sessions/{sid}"))
             for sid in ids}  # fmt: skip
    early = [f"{sid}: {s['state']} ({s['abort_reason']})" for sid, s in ended.items()
             if s["state"] != "running"]  # fmt: skip
    expected = 2 * n * 20.0 * window_s
    if passed(latencies, expected) and kind == "process":
        clinic.boards.spawn(next_n)
    clinic.end_sessions(ids)
    return {
        "n": n, "messages": len(latencies), "expected": expected,
        "p50_ms": percentile(latencies, 50), "p99_ms": percentile(latencies, 99),
        "max_ms": max(latencies) if latencies else math.nan, "dropped": float(sum(drops)),
        "service_cpu": cpu["service"], "boards_cpu": cpu["boards"],
        "viewers_cpu": cpu["viewers"], "load": cpu["load"], "ended_early": early,
        "board_processes": cpu["board_processes"],
    }  # fmt: skip


def run_ladder(clinic: Clinic, ladder: list[int], window_s: float, kind: str) -> tuple[
        int, list[dict[str, Any]]]:  # fmt: skip
    """Steps of ``ladder`` until the first failing one; (largest passing N, the rows)."""
    rows: list[dict[str, Any]] = []
    best = 0
    for k, n in enumerate(ladder):
        r = measure_sessions(clinic, n, window_s, ladder[min(k + 1, len(ladder) - 1)], kind)
        rows.append(r)
        print(f"[{kind}] N={n}: p99 {r['p99_ms']:.1f} ms, "
              f"{100 * r['messages'] / r['expected']:.1f} % delivered", file=sys.stderr,
              flush=True)  # fmt: skip
        if not passed_row(r):
            break
        best = n
    return best, rows


def passed_row(r: dict[str, Any]) -> bool:
    return bool(r["p99_ms"] < LATENCY_TARGET_MS and r["messages"] >= MIN_DELIVERED * r["expected"])


def print_ladder(title: str, rows: list[dict[str, Any]]) -> None:
    print(title)
    print(f"{'N':>4} {'msgs':>7} {'expected':>9} {'p50 ms':>8} {'p99 ms':>8} {'max ms':>8} "
          f"{'dropped':>8} {'svc CPU':>8} {'boards CPU':>10} {'viewers':>8} {'load':>5}")
    for r in rows:
        print(f"{r['n']:>4} {r['messages']:>7} {r['expected']:>9.0f} {r['p50_ms']:>8.1f} "
              f"{r['p99_ms']:>8.1f} {r['max_ms']:>8.1f} {r['dropped']:>8.0f} "
              f"{100 * r['service_cpu']:>7.0f}% {100 * r['boards_cpu']:>9.0f}% "
              f"{100 * r['viewers_cpu']:>7.0f}% {r['load']:>5.1f}")  # fmt: skip
        for line in r["ended_early"]:
            print(f"     session ended during the window: {line}")


# --- API latency ------------------------------------------------------------------------------


def measure_api(clinic: Clinic, session_id: int, rate_hz: float, duration_s: float) -> dict:
    for k in range(49):
        check(clinic.http.post("/patients", json={"identifier": f"BENCH-P{k:03d}",
                                                  "affected_hand": "left"}), 201)  # fmt: skip
    paths = ["/patients?limit=50", f"/patients/{clinic.pid}/sessions/{session_id}/summary"]
    for p in paths:  # warm the connection pool and the caches
        check(clinic.http.get(p))
    results: dict[str, list[float]] = {p: [] for p in paths}
    errors = [0]
    clients: queue.Queue[httpx.Client] = queue.Queue()
    for _ in range(CLIENT_THREADS):  # made and connected before the clock starts
        c = httpx.Client(base_url=clinic.svc.base, timeout=10.0, headers=dict(clinic.http.headers))
        check(c.get(paths[1]))
        clients.put(c)

    def one(path: str) -> None:
        client = clients.get()
        try:
            t0 = time.perf_counter()
            r = client.get(path)
            dt = 1e3 * (time.perf_counter() - t0)
        finally:
            clients.put(client)
        if r.status_code == 200:
            results[path].append(dt)
        else:
            errors[0] += 1

    serial = {p: [] for p in paths}  # closed loop, one at a time: the service time
    for k in range(40):
        t = time.perf_counter()
        check(clinic.http.get(paths[k % 2]))
        serial[paths[k % 2]].append(1e3 * (time.perf_counter() - t))
    def server_cpu_s() -> float:
        """User + system CPU time (s) the service process has used so far (Linux /proc)."""
        stat = Path(f"/proc/{clinic.svc.proc.pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(stat[11]) + int(stat[12])) / os.sysconf("SC_CLK_TCK")

    n = int(rate_hz * duration_s)
    cpu0 = server_cpu_s()
    t0 = time.perf_counter()
    with ThreadPoolExecutor(CLIENT_THREADS) as pool:
        for k in range(n):
            delay = t0 + k / rate_hz - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            pool.submit(one, paths[k % 2])
    achieved = n / (time.perf_counter() - t0)
    cpu_ms = 1e3 * (server_cpu_s() - cpu0) / n  # load-robust: CPU/request
    return {
        "list_p50": percentile(results[paths[0]], 50),
        "list_p99": percentile(results[paths[0]], 99),
        "summary_p50": percentile(results[paths[1]], 50),
        "summary_p99": percentile(results[paths[1]], 99),
        "list_serial_p50": percentile(serial[paths[0]], 50),
        "summary_serial_p50": percentile(serial[paths[1]], 50),
        "rate": achieved, "errors": errors[0], "server_cpu_ms_per_request": cpu_ms,
    }  # fmt: skip


# --- storage ----------------------------------------------------------------------------------


def measure_storage(folder: str, minutes: float = 30.0, fingers: int = 4) -> dict[str, float]:
    from app.db import migrate
    from app.db.models import Patient, TherapySession
    from app.db.session import make_engine, make_session_factory
    from app.sessions.chunk_writer import ChunkWriter
    from app.sessions.persistence import SessionRecorder
    from device.contract import FINGER_IDS

    path = Path(folder) / "storage.db"
    url = f"sqlite:///{path}"
    migrate.upgrade(url)
    engine = make_engine(url)
    factory = make_session_factory(engine)
    with factory() as db:
        p = Patient(identifier="STORE-1", affected_hand="right")
        db.add(p)
        db.flush()
        s = TherapySession(patient_id=p.id, protocol={"kind": "passive"}, state="running")
        db.add(s)
        db.commit()
        sid = s.id
    with engine.connect() as c:
        c.exec_driver_sql("PRAGMA wal_checkpoint(TRUNCATE)")
    before = path.stat().st_size
    writer = ChunkWriter(factory)
    rec = SessionRecorder(factory, sid, FINGER_IDS[:fingers], lambda _m: None, lambda d, s: {},
                          writer)  # fmt: skip
    rng = np.random.default_rng(0)
    n = int(minutes * 60 * 20)
    per_chunk = 10  # 0.5 s at 20 Hz
    t0 = time.perf_counter()
    for c0 in range(0, n, per_chunk):
        t = [k * 0.05 for k in range(c0, min(n, c0 + per_chunk))]
        rows = [[(20 + 15 * math.sin(0.3 * x + f), -2.0 + 0.1 * math.sin(x), rng.normal(1, .5),
                  0.4, 0.9, 0.6 + 0.3 * math.sin(x), 0.4, 20.0, 1.0, 0.0)
                 for f in range(fingers)] for x in t]  # fmt: skip
        rec.chunk(t, rows)
    rec.close(timeout_s=600.0)
    writer.close()
    elapsed = time.perf_counter() - t0
    with engine.connect() as c:
        c.exec_driver_sql("PRAGMA wal_checkpoint(TRUNCATE)")
    engine.dispose()
    growth = path.stat().st_size - before
    return {
        "samples": float(n), "chunks": float(rec.chunks_written),
        "payload_bytes": float(rec.bytes_written), "file_bytes": float(growth),
        "chunks_per_s": rec.chunks_written / elapsed, "samples_per_s": n / elapsed,
        "seconds": elapsed, "failures": float(rec.write_failures),
        "transactions": float(writer.transactions),
    }  # fmt: skip


# --- main -------------------------------------------------------------------------------------


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short windows, fewer steps (< 60 s)")
    ap.add_argument("--only", choices=["api"], help="only the API latency (api_* keys)")
    args = ap.parse_args()
    ladder = [1, 2] if args.quick else [1, 2, 4, 6, 8, 10, 12, 15, 20, 25, 30, 40]
    sim_ladder = [2, 4] if args.quick else [2, 4, 6, 8, 10, 12, 15, 20, 25, 30, 40]
    window_s = 2.0 if args.quick else 10.0
    api_s = 3.0 if args.quick else 10.0
    boards = Boards()
    if args.only == "api":
        with tempfile.TemporaryDirectory(prefix="exohand-bench-") as folder:
            svc = Service(folder)
            try:
                clinic = Clinic(svc, boards)
                api = measure_api(clinic, clinic.ended_session(), 100.0, api_s)
            finally:
                svc.close()
                boards.close()
        print_table([
            ("load average (1 min)", f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs"),
            ("one request at a time p50", f"list {api['list_serial_p50']:.1f} ms, "
                                          f"summary {api['summary_serial_p50']:.1f} ms"),
            ("API rate achieved", f"{api['rate']:.1f} req/s ({api['errors']} errors)"),
            ("service CPU per request", f"{api['server_cpu_ms_per_request']:.2f} ms"),
            ("patient list p50/p99", f"{api['list_p50']:.1f} / {api['list_p99']:.1f} ms"),
            ("session summary p50/p99", f"{api['summary_p50']:.1f} / {api['summary_p99']:.1f} ms"),
        ])  # fmt: skip
        emit({"api_p99_ms": round(max(api["list_p99"], api["summary_p99"]), 2),
              "api_list_p50_ms": round(api["list_p50"], 2),
              "api_list_p99_ms": round(api["list_p99"], 2),
              "api_summary_p50_ms": round(api["summary_p50"], 2),
              "api_summary_p99_ms": round(api["summary_p99"], 2),
              "api_cpu_ms_per_request": round(api["server_cpu_ms_per_request"], 3),
              "quick": args.quick})  # fmt: skip
        return
    with tempfile.TemporaryDirectory(prefix="exohand-bench-") as folder:
        storage = measure_storage(folder)
        boards.spawn(1)  # starts while the service does
        svc = Service(folder)
        try:
            clinic = Clinic(svc, boards)
            ended = clinic.ended_session()
            api = measure_api(clinic, ended, 100.0, api_s)
            clinic.new_boards()  # the API's board stops: the process ladder gets fresh ones
            clinic.boards.spawn(ladder[0])
            best, rows = run_ladder(clinic, ladder, window_s, "process")
            board_rss = clinic.boards.rss_mb() / max(1, len(clinic.boards.endpoints))
            clinic.new_boards()  # no board process during the sim:// ladder
            best_sim, sim_rows = run_ladder(clinic, sim_ladder, window_s, "sim")
        except Exception:
            print(f"the service's log ends with:\n{svc.log_tail()}", file=sys.stderr)
            raise
        finally:
            svc.close()
            clinic.boards.close()
            boards.close()
    per_board = [r["boards_cpu"] / r["board_processes"] for r in rows if r["board_processes"]]
    board_cpu = float(np.median(per_board)) if per_board else math.nan
    print_ladder("concurrent 4-finger sessions, 2 viewers each; each board an exohand emulator "
                 "process reached over socket://", rows)  # fmt: skip
    print_ladder("the same on in-process sim:// boards (paced to real time), no board process",
                 sim_rows)  # fmt: skip
    print_table([
        ("max sessions: board processes / sim:// boards", f"{best} / {best_sim}"),
        ("one board process", f"{100 * board_cpu:.0f} % of a core (median over the windows), "
                              f"{board_rss:.0f} MB RSS; {os.cpu_count()} CPUs hold "
                              f"{os.cpu_count() / board_cpu if board_cpu > 0 else math.nan:.0f}"
                              " boards and nothing else"),
        ("CPU: share of one core in the window", "columns svc / boards / viewers above"),
        ("load average (1 min) at the end", f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs"),
        ("one request at a time p50", f"list {api['list_serial_p50']:.1f} ms, "
                                      f"summary {api['summary_serial_p50']:.1f} ms"),
        ("API rate achieved", f"{api['rate']:.1f} req/s ({api['errors']} errors)"),
        ("patient list p50/p99", f"{api['list_p50']:.1f} / {api['list_p99']:.1f} ms"),
        ("session summary p50/p99", f"{api['summary_p50']:.1f} / {api['summary_p99']:.1f} ms"),
        ("30-min 4-finger session", f"{storage['file_bytes']:.0f} B in the SQLite file, "
                                    f"{storage['payload_bytes']:.0f} B payload, "
                                    f"{storage['chunks']:.0f} chunks in "
                                    f"{storage['transactions']:.0f} transactions"),
        ("telemetry write throughput", f"{storage['chunks_per_s']:.0f} chunks/s = "
                                       f"{storage['samples_per_s']:.0f} samples/s "
                                       f"({storage['samples_per_s'] / 20.0:.0f} sessions)"),
    ])  # fmt: skip
    emit({
        "max_sessions_p99_under_100ms": best,
        "api_p99_ms": round(max(api["list_p99"], api["summary_p99"]), 2),
        "session_30min_bytes": int(storage["file_bytes"]),
        "session_30min_payload_bytes": int(storage["payload_bytes"]),
        "telemetry_write_samples_per_s": round(storage["samples_per_s"]),
        "api_list_p50_ms": round(api["list_p50"], 2),
        "api_summary_p50_ms": round(api["summary_p50"], 2),
        "sessions_p99_ms": {str(r["n"]): round(r["p99_ms"], 1) for r in rows},
        "sessions_p50_ms": {str(r["n"]): round(r["p50_ms"], 1) for r in rows},
        "sessions_delivered": {str(r["n"]): round(r["messages"] / r["expected"], 3)
                               for r in rows},  # fmt: skip
        "sessions_service_cpu": {str(r["n"]): round(r["service_cpu"], 2) for r in rows},
        "sessions_boards_cpu": {str(r["n"]): round(r["boards_cpu"], 2) for r in rows},
        "board_process_cpu_share": round(board_cpu, 3),
        "board_process_rss_mb": round(board_rss, 1),
        "max_sessions_sim_boards": best_sim,
        "sessions_sim_p99_ms": {str(r["n"]): round(r["p99_ms"], 1) for r in sim_rows},
        "sessions_sim_delivered": {str(r["n"]): round(r["messages"] / r["expected"], 3)
                                   for r in sim_rows},  # fmt: skip
        "sessions_sim_service_cpu": {str(r["n"]): round(r["service_cpu"], 2) for r in sim_rows},
        "load_average_1min": round(os.getloadavg()[0], 1),
        "quick": args.quick,
    })  # fmt: skip


if __name__ == "__main__":
    main()
