"""Load benchmark of the clinic service (issue 11): no collapse under closed-loop clients.

The service runs as its own process (``exohand serve`` on 127.0.0.1, a fresh SQLite file,
then a fresh database on the local PostgreSQL server). Throughout, one passive 4-finger
session runs on the demo ``emulator://`` device with a WebSocket viewer in this process
counting its telemetry in 1-s buckets. For each concurrency N of 20, 60, 200 and 500, N
closed-loop clients (each sends its next request as soon as the previous one is answered,
over its own keep-alive HTTP/1.1 connection) load the service for a fixed window (after a
short warm-up), with a therapist's dashboard mix of authenticated requests: patient list
(50 patients), one patient, the patient's sessions, an ended session's summary,
``/api/v1/health`` and a small share of writes (a patient's notes). The clients run in a
separate process (``--worker``: a minimal asyncio HTTP/1.1 client on
``asyncio.open_connection`` under uvloop, not httpx: its CPU share of one core is printed;
the one-off comparison with httpx on ``/health`` too). During each window, in this process:

* a health probe polls ``GET /api/v1/health`` every 100 ms (its own connection);
* e-stops on a second session (a second ``emulator://`` device): schedule a session from
  the prescription, start it, connect a viewer, wait for telemetry with the fingers driven,
  ``POST .../estop``; the time from sending the request to the first telemetry message on
  that viewer whose fingers all show ``pwm == 0`` (and the HTTP answer's time and status).

Figures (the last line, JSON; the top-level figures are the worst over both backends, each
backend's own under ``sqlite`` / ``postgresql``):

* ``throughput_ratio_200_vs_20``: answered requests/s at 200 clients over that at 20
  (median over the repeats of a window; repeats alternate the order of the concurrencies,
  so the drift of a run's work per request weighs on all alike); target >= 0.9.
* ``timeouts_500_clients``: requests sent in the 500-client windows without any answer:
  none within 10 s, or the connection failed before one (a fast 503 is an answer); the
  connection is then closed and a new one opened. Target 0.
* ``live_rate_min_under_load``: worst complete 1-s bucket of the live viewer during any
  window (telemetry messages; nominal 20); target >= 19. A live session that ends during a
  window (e.g. aborted by a watchdog) counts 0 for the rest of it, the table says why, and
  a new live session runs from the next window on.
* ``telemetry_stored_fraction_under_load``: at the end the live session is stopped; the
  samples stored in ``telemetry_chunks`` (decoded) up to the session time of the runner's
  last ``GET .../live`` (polled after every window) over the samples it reported then,
  summed over the live sessions; target 1.0.
* ``estop_p99_ms_under_load``: request sent -> PWM 0 seen in telemetry, over every e-stop
  of every window; an e-stop whose PWM 0 never shows in telemetry (within 5 s, or the
  stream closed first) counts as 5000 ms. Target <= 150. Also printed per e-stop: the HTTP
  answer, the stream's ``estop`` event and the stream's close after the request (the
  backend objects carry ``estop_http_p99_ms`` and ``estop_event_p99_ms``).
* ``health_p99_ms_under_load``: the health probe over every window; target <= 100.
* ``stall_to_safe_ms``: in-process (a child process, ``--only stall``): the app made by
  ``app.main.create_app`` served by uvicorn in a thread on a temp SQLite, a passive session
  on the ``emulator://`` device, its samples subscribed on the driver. (a) the event loop
  stalled for 1 s (``loop.call_soon_threadsafe(time.sleep, 1.0)``), (b) the runner stalled
  for 1 s once (the program's ``step``); each from the stall's start to the first sample
  with every driven finger at ``pwm == 0`` (median of the repeats); the figure is the
  larger. Not safe within 3 s counts as 3000 ms (``stall.*_never`` says so). Target <= 300.
  The same child also times an e-stop request -> PWM 0 on the device's samples, without
  load (``stall.estop_*``): the device side of the e-stop, for reference.

Usage: ``python bench/load.py [--quick] [--only sqlite|postgresql|stall] [--window S]``.
The full run: every window 15 s after a 2 s warm-up, twice (interleaved), 3 e-stops per
window, on both backends (~6 min). ``--quick``: SQLite only, one 3-s window per
concurrency, one e-stop each, one stall of each kind (< 60 s), the same keys. The top-level
figures are the worst over the backends run (``run.backends``); a PostgreSQL server that
does not answer is reported in the table and as ``postgresql.skipped``. Everything started
(service, load clients, PostgreSQL database) is stopped or dropped at the end, on error too.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import math
import os
import random
import resource
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

BENCH_DIR = Path(__file__).resolve().parent
sys.path[:] = (
    [str(BENCH_DIR.parent)]
    + [p for p in sys.path if Path(p or ".").resolve() != BENCH_DIR]
    + [str(BENCH_DIR)]
)
from service import PASSWORD, Boards, Clinic, Service, check, cpu_s, die_with_parent  # noqa: E402

CONCURRENCY = (20, 60, 200, 500)
ANSWER_TIMEOUT_S = 10.0
HEALTH_PERIOD_S = 0.1
ESTOP_SEEN_TIMEOUT_S = 5.0  # PWM 0 not seen by then: counted as this (a failure)
STALL_S = 1.0
STALL_BOUND_S = 3.0
PG_ADMIN = "host=127.0.0.1 port=5432 user=postgres dbname=postgres"
PG_URL = "postgresql+psycopg://postgres@127.0.0.1:5432/{db}"
# the dashboard's mix: (weight, method, path template, body)
MIX = (
    (25, "GET", "/api/v1/patients?limit=50", None),
    (20, "GET", "/api/v1/patients/{pid}", None),
    (20, "GET", "/api/v1/patients/{pid}/sessions?limit=20", None),
    (20, "GET", "/api/v1/patients/{pid}/sessions/{ended}/summary", None),
    (10, "GET", "/api/v1/health", None),
    (5, "PATCH", "/api/v1/patients/{wpid}", '{{"notes": "load bench {n}"}}'),
)


# --- a minimal HTTP/1.1 client ------------------------------------------------------------


class NoAnswerError(Exception):
    """The request got no HTTP answer: ``timeout`` (none within the bound) or not."""

    def __init__(self, timeout: bool, detail: str) -> None:
        super().__init__(detail)
        self.timeout = timeout


class Http:
    """One keep-alive HTTP/1.1 connection to ``host:port`` (opened on first use, closed and
    reopened after a timeout or a failure). Cheap: a request is one write and a few reads."""

    def __init__(self, host: str, port: int, token: str | None = None,
                 timeout_s: float = ANSWER_TIMEOUT_S) -> None:  # fmt: skip
        self.host, self.port, self.timeout_s = host, port, timeout_s
        self._auth = f"Authorization: Bearer {token}\r\n" if token else ""
        self.reader: asyncio.StreamReader | None = None
        self.writer: asyncio.StreamWriter | None = None
        self.opened = 0  # connections opened (1 + reconnects)

    async def connect(self) -> None:
        self.reader, self.writer = await asyncio.open_connection(self.host, self.port)
        self.opened += 1

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
        self.reader = self.writer = None

    async def request(
        self, method: str, path: str, body: str | None = None, timeout_s: float | None = None,
    ) -> tuple[int, dict[str, str], bytes]:  # fmt: skip
        """(status, headers with lower-case names, body) within ``timeout_s`` (default the
        connection's); :class:`NoAnswerError` otherwise."""
        timeout_s = self.timeout_s if timeout_s is None else timeout_s
        try:
            async with asyncio.timeout(timeout_s):
                if self.writer is None:
                    await self.connect()
                assert self.reader is not None and self.writer is not None
                data = body.encode() if body is not None else b""
                head = (f"{method} {path} HTTP/1.1\r\nHost: {self.host}:{self.port}\r\n"
                        f"{self._auth}")  # fmt: skip
                if body is not None:
                    head += f"Content-Type: application/json\r\nContent-Length: {len(data)}\r\n"
                self.writer.write(head.encode() + b"\r\n" + data)
                return await self._response()
        except TimeoutError:
            self.close()
            raise NoAnswerError(True, f"no answer within {timeout_s:g} s") from None
        except (OSError, asyncio.IncompleteReadError, asyncio.LimitOverrunError,
                ValueError) as err:  # fmt: skip
            self.close()
            raise NoAnswerError(False, f"{type(err).__name__}: {err}") from None

    async def _response(self) -> tuple[int, dict[str, str], bytes]:
        assert self.reader is not None
        raw = await self.reader.readuntil(b"\r\n\r\n")
        lines = raw.decode("latin-1").split("\r\n")
        parts = lines[0].split(" ", 2)
        if len(parts) < 2 or not parts[0].startswith("HTTP/1."):
            raise ValueError(f"not an HTTP/1.x status line: {lines[0]!r}")
        status = int(parts[1])
        headers: dict[str, str] = {}
        for line in lines[1:]:
            if line:
                name, _, value = line.partition(":")
                headers[name.strip().lower()] = value.strip()
        if "content-length" in headers:
            payload = await self.reader.readexactly(int(headers["content-length"]))
        elif headers.get("transfer-encoding", "").lower() == "chunked":
            parts: list[bytes] = []
            for _ in range(100_000):  # bounded: a chunk per read
                size = int((await self.reader.readuntil(b"\r\n")).split(b";")[0], 16)
                parts.append((await self.reader.readexactly(size + 2))[:-2])  # data, CRLF
                if size == 0:
                    break
            payload = b"".join(parts)
        elif status in (204, 304) or status < 200:
            payload = b""
        else:  # delimited by the connection's end
            payload = await self.reader.read()
            self.close()
        if headers.get("connection", "").lower() == "close":
            self.close()
        return status, headers, payload


def status_class(status: int) -> str:
    if 200 <= status < 300:
        return "2xx"
    if 400 <= status < 500:
        return "4xx"
    if status == 503:
        return "503"
    if status >= 500:
        return "5xx"
    return "other"


# --- the load clients (run in their own process: --worker) ----------------------------------


@dataclass
class ClientStats:
    """What the closed-loop clients saw in the window."""

    answered: int = 0  # answers that arrived in the window
    latencies_ms: list[float] = field(default_factory=list)
    statuses: dict[str, int] = field(default_factory=dict)
    retry_after_503: int = 0
    timeouts: int = 0  # sent in the window, no answer within the bound
    failed: int = 0  # sent in the window, the connection failed before an answer
    reconnects: int = 0
    examples: list[str] = field(default_factory=list)


async def closed_loop(
    conn: Http, requests: list[tuple[str, str, str | None]], rng: random.Random,
    t_start: float, t_end: float, stats: ClientStats, max_requests: int = 1_000_000,
) -> None:  # fmt: skip
    """One client: its next request as soon as the previous one is answered, until
    ``t_end`` (wall time); what arrives in ``[t_start, t_end)`` is counted."""
    for k in range(max_requests):
        t_send = time.time()
        if t_send >= t_end:
            break
        method, path, body = requests[rng.randrange(len(requests))]
        t0 = time.perf_counter()
        try:
            status, headers, _ = await conn.request(
                method, path, body.format(n=k) if body else None
            )
        except NoAnswerError as err:
            if t_send >= t_start:
                if err.timeout:
                    stats.timeouts += 1
                else:
                    stats.failed += 1
                if len(stats.examples) < 5:
                    stats.examples.append(f"{method} {path}: {err}")
            stats.reconnects += 1
            continue
        t_done = time.time()
        if t_start <= t_done < t_end:
            stats.answered += 1
            stats.latencies_ms.append(1e3 * (time.perf_counter() - t0))
            c = status_class(status)
            stats.statuses[c] = stats.statuses.get(c, 0) + 1
            if status == 503 and "retry-after" in headers:
                stats.retry_after_503 += 1


def weighted_requests(ids: dict[str, int]) -> list[tuple[str, str, str | None]]:
    """The mix as a list to draw from uniformly (each entry ``weight`` times)."""
    out: list[tuple[str, str, str | None]] = []
    for weight, method, path, body in MIX:
        out += [(method, path.format(**ids), body)] * weight
    return out


async def worker(cfg: dict[str, Any]) -> dict[str, Any]:
    """``cfg["clients"]`` closed-loop clients; prints a ready line with the window's times,
    returns the window's counts."""
    n = int(cfg["clients"])
    conns = [Http("127.0.0.1", int(cfg["port"]), cfg["token"]) for _ in range(n)]
    sem = asyncio.Semaphore(50)

    async def connect(c: Http) -> None:
        async with sem:
            await c.connect()

    async with asyncio.timeout(30.0):
        await asyncio.gather(*(connect(c) for c in conns))
    t_start = time.time() + float(cfg["warm_up_s"])
    t_end = t_start + float(cfg["window_s"])
    print(json.dumps({"ready": True, "t_start": t_start, "t_end": t_end}), flush=True)
    requests = weighted_requests(cfg["ids"])
    stats = ClientStats()
    cpu: dict[str, float] = {}

    async def account() -> None:
        await asyncio.sleep(max(0.0, t_start - time.time()))
        r = resource.getrusage(resource.RUSAGE_SELF)
        cpu["t0"], cpu["c0"] = time.time(), r.ru_utime + r.ru_stime
        await asyncio.sleep(max(0.0, t_end - time.time()))
        r = resource.getrusage(resource.RUSAGE_SELF)
        cpu["share"] = (r.ru_utime + r.ru_stime - cpu["c0"]) / (time.time() - cpu["t0"])

    try:
        async with asyncio.timeout(t_end - time.time() + ANSWER_TIMEOUT_S + 20.0):
            await asyncio.gather(account(), *(
                closed_loop(c, requests, random.Random(int(cfg["seed"]) * 100_003 + i),
                            t_start, t_end, stats)
                for i, c in enumerate(conns)))  # fmt: skip
    finally:
        for c in conns:
            c.close()
    lat = sorted(stats.latencies_ms)
    return {
        "clients": n, "window_s": t_end - t_start, "answered": stats.answered,
        "rps": stats.answered / (t_end - t_start), "statuses": stats.statuses,
        "retry_after_503": stats.retry_after_503, "timeouts": stats.timeouts,
        "failed": stats.failed, "reconnects": stats.reconnects,
        "p50_ms": quantile(lat, 0.50), "p99_ms": quantile(lat, 0.99),
        "max_ms": lat[-1] if lat else math.nan, "cpu_share": cpu.get("share", math.nan),
        "examples": stats.examples,
    }  # fmt: skip


def quantile(sorted_values: list[float], q: float) -> float:
    """Linear-interpolated quantile (numpy's default) of an ascending list; NaN if empty."""
    if not sorted_values:
        return math.nan
    pos = q * (len(sorted_values) - 1)
    lo = math.floor(pos)
    hi = min(lo + 1, len(sorted_values) - 1)
    a, b = sorted_values[lo], sorted_values[hi]
    if pos == lo or a == b:
        return a
    return b if math.isinf(b) else a + (b - a) * (pos - lo)


def run_worker() -> None:
    cfg = json.loads(sys.argv[sys.argv.index("--worker") + 1])
    try:
        import uvloop

        uvloop.install()
    except ImportError:
        pass
    print(json.dumps(asyncio.run(worker(cfg))), flush=True)


# --- the service under load ------------------------------------------------------------------


def LoadService(folder: str, database_url: str) -> Service:  # noqa: N802 (a constructor)
    """``exohand serve`` on ``database_url``, as a clinic runs it (the emulator warmed at
    start-up); ``bench/service.py``'s service otherwise (cheap password hashing)."""
    return Service(folder, database_url, warm_emulator=True)


class PgDatabase:
    """A fresh database on the local PostgreSQL server, dropped by :meth:`drop`."""

    def __init__(self) -> None:
        import psycopg

        self.name = f"exohand_load_{os.getpid()}_{random.randrange(10**6)}"
        with psycopg.connect(PG_ADMIN, autocommit=True, connect_timeout=3) as c:
            c.execute(f'CREATE DATABASE "{self.name}"')
        self.url = PG_URL.format(db=self.name)

    def drop(self) -> None:
        import psycopg

        with psycopg.connect(PG_ADMIN, autocommit=True, connect_timeout=5) as c:
            c.execute(f'DROP DATABASE IF EXISTS "{self.name}" WITH (FORCE)')


def pg_unreachable() -> str | None:
    """Why the local PostgreSQL server cannot be used, or None."""
    try:
        import psycopg

        with psycopg.connect(PG_ADMIN, connect_timeout=3) as c:
            c.execute("SELECT 1")
    except Exception as err:  # any failure: report SQLite only
        first = str(err).strip().splitlines()[0] if str(err).strip() else ""
        return f"unreachable ({type(err).__name__}: {first}): SQLite figures only"
    return None


class LiveViewer:
    """A WebSocket viewer of one session: the arrival times (wall) of its telemetry and, with
    ``keep``, every telemetry message with its arrival (``time.perf_counter``)."""

    def __init__(self, url: str, token: str, keep: bool = False) -> None:
        self.url, self.token, self.keep = url, token, keep
        self.arrivals: list[float] = []
        self.messages: list[tuple[float, dict[str, Any]]] = []
        self.events: list[tuple[float, dict[str, Any]]] = []
        self.dropped = 0
        self.ended: str | None = None
        self.ended_at: float | None = None  # perf_counter
        self._changed = asyncio.Event()
        self._task: asyncio.Task[None] | None = None
        self._ws: Any = None

    async def start(self) -> LiveViewer:
        import websockets

        self._ws = await asyncio.wait_for(
            websockets.connect(self.url, max_queue=None, open_timeout=10), 15.0
        )
        await self._ws.send(json.dumps({"token": self.token}))
        self._task = asyncio.create_task(self._read())
        return self

    async def _read(self) -> None:
        import websockets

        try:
            async for raw in self._ws:
                now, perf = time.time(), time.perf_counter()
                msg = json.loads(raw)
                if msg["type"] == "telemetry":
                    self.arrivals.append(now)
                    if self.keep:
                        self.messages.append((perf, msg))
                        self._changed.set()
                elif msg["type"] == "dropped":
                    self.dropped += int(msg["count"])
                elif msg["type"] in ("event", "alarm") and self.keep:
                    self.events.append((perf, msg))
        except websockets.ConnectionClosed as err:
            self.ended = f"closed {err.rcvd.code if err.rcvd else '?'}"
        else:
            self.ended = f"closed {self._ws.close_code}"
        finally:
            self.ended_at = time.perf_counter()
            self._changed.set()

    async def message(self, k: int, timeout_s: float) -> tuple[float, dict[str, Any]] | None:
        """Telemetry message ``k`` (0 = the first) with its arrival; None if it has not
        arrived within ``timeout_s`` or the stream ended before it."""
        deadline = time.monotonic() + timeout_s
        while len(self.messages) <= k and self.ended is None:
            self._changed.clear()
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._changed.wait(), left)
        return self.messages[k] if len(self.messages) > k else None

    async def close(self) -> None:
        if self._ws is not None:
            with contextlib.suppress(Exception):
                await asyncio.wait_for(self._ws.close(), 5.0)
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await self._task


def pwms(msg: dict[str, Any]) -> list[float]:
    return [float(f["pwm"]) for f in msg["fingers"].values()]


def min_bucket(arrivals: list[float], t_start: float, t_end: float) -> int | None:
    """The fewest messages in a complete 1-s bucket of ``[t_start, t_end)``."""
    n = int(t_end - t_start)
    if n < 1:
        return None
    counts = [0] * n
    for t in arrivals:
        k = math.floor(t - t_start)
        if 0 <= k < n:
            counts[k] += 1
    return min(counts)


class Bench:
    """One backend's service prepared for the windows (see the module doc)."""

    def __init__(self, svc: Service) -> None:
        self.svc = svc
        self.check = check
        self.clinic = Clinic(svc, Boards())  # type: ignore[arg-type] (its base and token())
        c = self.clinic
        devices = check(c.admin.get("/devices", params={"limit": 200}))["items"]
        self.live_device = next(d["id"] for d in devices
                                if d["connection_url"].startswith("emulator://"))  # fmt: skip
        self.estop_device = check(c.admin.post("/devices", json={
            "serial": "LOAD-ESTOP", "fingers_fitted": ["index", "middle", "ring", "little"],
            "connection_url": "emulator://?seed=1"}), 201)["id"]  # fmt: skip
        patients = [check(c.http.post("/patients", json={
            "identifier": f"LOAD-P{k:03d}", "affected_hand": "left"}), 201)["id"]
            for k in range(49)]  # fmt: skip
        self.write_pid = patients[0]
        self.ended_sid = 0  # set by the first e-stop (an aborted session with its summary)
        # the live sessions: one, unless it ended during a window (the next one replaces it)
        self.live: list[dict[str, Any]] = []
        self.start_live()

    def start_live(self) -> int:
        """A new live session on the demo device (the previous one has ended)."""
        c = self.clinic
        sid = self.schedule(self.live_device)
        self.check(c.http.post(f"/patients/{c.pid}/sessions/{sid}/start", json={}))
        self.live.append({"sid": sid, "status": {}})
        return sid

    @property
    def live_sid(self) -> int:
        return int(self.live[-1]["sid"])

    def session(self, sid: int) -> dict[str, Any]:
        c = self.clinic
        return dict(self.check(c.http.get(f"/patients/{c.pid}/sessions/{sid}")))

    def schedule(self, device_id: int) -> int:
        c = self.clinic
        return int(self.check(c.http.post(f"/patients/{c.pid}/sessions", json={
            "prescription_id": c.rx, "device_id": device_id}), 201)["id"])  # fmt: skip

    def ids(self) -> dict[str, int]:
        return {"pid": self.clinic.pid, "ended": self.ended_sid, "wpid": self.write_pid}

    def ws_url(self, sid: int) -> str:
        return self.clinic.ws_url(sid)

    def poll_live(self) -> dict[str, Any]:
        """The runner's live view of the current live session (kept while it is live)."""
        c = self.clinic
        r = self.check(c.http.get(f"/patients/{c.pid}/sessions/{self.live_sid}/live"))
        if r.get("live"):
            self.live[-1]["status"] = r
        return dict(r)


async def estop_once(bench: Bench, http: Http, not_before: float = 0.0) -> dict[str, Any]:
    """One e-stop on a fresh session of the second device (see the module doc), fired once
    the fingers are driven, not before ``not_before`` (wall time)."""
    c = bench.clinic
    base = f"/api/v1/patients/{c.pid}/sessions"
    out: dict[str, Any] = {"fired": None, "seen_ms": None, "http_ms": None, "status": None,
                           "event_ms": None, "closed_ms": None, "note": ""}  # fmt: skip
    status, _, body = await http.request(
        "POST", base, json.dumps({"prescription_id": c.rx, "device_id": bench.estop_device}), 30
    )
    if status != 201:
        out["note"] = f"schedule: {status} {body[:200]!r}"
        return out
    sid = json.loads(body)["id"]
    out["session"] = sid
    viewer: LiveViewer | None = None
    try:
        t0 = time.perf_counter()
        status, _, body = await http.request("POST", f"{base}/{sid}/start", "{}", 30.0)
        out["start_ms"] = 1e3 * (time.perf_counter() - t0)
        if status != 200:
            out["note"] = f"start: {status} {body[:200]!r}"
            return out
        viewer = await LiveViewer(bench.ws_url(sid), c.token, keep=True).start()

        async def driven(k: int) -> tuple[int, dict[str, Any] | None]:
            """The first message from ``k`` on with every finger driven (PWM not 0), within
            5 s; else the last one seen (None: none)."""
            got, last = await viewer.message(k, 10.0), None
            deadline = time.monotonic() + 5.0
            while got is not None:
                last = got[1]
                if all(pwms(last)) or time.monotonic() > deadline:
                    break
                k += 1
                got = await viewer.message(k, 2.0)
            return k + 1, last

        k, msg = await driven(0)
        if msg is not None and time.time() < not_before:
            await asyncio.sleep(not_before - time.time())
            k, msg = await driven(len(viewer.messages))
        if msg is None:
            out["note"] = f"no telemetry before the e-stop ({viewer.ended})"
            return out
        if not any(pwms(msg)):
            out["note"] = "fingers at PWM 0 before the e-stop"
        k = len(viewer.messages)  # the first message not yet seen when the request goes
        events = len(viewer.events)
        out["fired"] = time.time()
        t0 = time.perf_counter()
        answer = asyncio.create_task(http.request("POST", f"{base}/{sid}/estop", "{}", 10.0))
        first = k
        deadline = time.monotonic() + ESTOP_SEEN_TIMEOUT_S
        while time.monotonic() < deadline:
            got = await viewer.message(k, max(0.01, deadline - time.monotonic()))
            if got is None:
                break
            if not any(pwms(got[1])):
                out["seen_ms"] = 1e3 * (got[0] - t0)
                break
            k += 1
        end_wait = time.monotonic() + 3.0  # the session ends: its estop event, the close
        while viewer.ended is None and time.monotonic() < end_wait:
            await viewer.message(len(viewer.messages), max(0.01, end_wait - time.monotonic()))
        stop_events = [p for p, e in viewer.events[events:] if e.get("kind") == "estop"]
        if stop_events:
            out["event_ms"] = 1e3 * (stop_events[0] - t0)
        if viewer.ended_at is not None:
            out["closed_ms"] = 1e3 * (viewer.ended_at - t0)
        if out["seen_ms"] is None:
            out["note"] = (f"PWM 0 not seen ({k - first} telemetry messages after the request, "
                           f"stream {viewer.ended or 'open'})")  # fmt: skip
        try:
            status, _, body = await answer
            out["http_ms"], out["status"] = 1e3 * (time.perf_counter() - t0), status
            if status == 200 and not json.loads(body).get("device_acknowledged"):
                out["note"] += " not acknowledged"
        except NoAnswerError as err:
            out["status"] = "no answer"
            out["note"] += f" estop: {err}"
    finally:
        if viewer is not None:
            await viewer.close()
        deadline = time.monotonic() + 30.0
        for _ in range(150):  # the device is free again once the session has ended
            if time.monotonic() > deadline:
                break
            try:
                status, _, body = await http.request("GET", f"{base}/{sid}", None, 10.0)
            except NoAnswerError:
                continue
            state = json.loads(body).get("state") if status == 200 else None
            if state in ("aborted", "completed"):
                break
            if state == "scheduled":  # never started: cancel it
                with contextlib.suppress(NoAnswerError):
                    await http.request("POST", f"{base}/{sid}/cancel",
                                       json.dumps({"reason": "load bench"}), 10.0)  # fmt: skip
            await asyncio.sleep(0.2)
    return out


async def estops(bench: Bench, http: Http, t_start: float, t_end: float, max_n: int,
                 out: list[dict[str, Any]]) -> None:  # fmt: skip
    """E-stops until the window's end (at most ``max_n``), the first prepared during the
    warm-up and fired at the window's start; those fired in the window are kept."""
    for _ in range(max_n + 2):
        if time.time() > t_end - 1.0 or sum(1 for e in out if e["fired"]) >= max_n:
            break
        try:
            e = await estop_once(bench, http, t_start)
        except NoAnswerError as err:
            e = {"fired": None, "seen_ms": None, "http_ms": None, "status": None,
                 "note": f"no answer: {err}"}  # fmt: skip
        if e["fired"] is None or t_start <= e["fired"] < t_end:
            out.append(e)


async def health_probe(http: Http, t_start: float, t_end: float, out: dict[str, Any]) -> None:
    """``GET /api/v1/health`` every 100 ms of the window (a slow answer skips slots)."""
    lat: list[float] = out.setdefault("latencies_ms", [])
    for k in range(int((t_end - t_start) / HEALTH_PERIOD_S) + 1):
        due = t_start + k * HEALTH_PERIOD_S
        if due >= t_end:
            break
        if due < time.time():
            continue
        await asyncio.sleep(due - time.time())
        t0 = time.perf_counter()
        try:
            status, _, _ = await http.request("GET", "/api/v1/health")
        except NoAnswerError:
            out["unanswered"] = out.get("unanswered", 0) + 1
            lat.append(1e3 * ANSWER_TIMEOUT_S)  # no answer: as slow as the bound
            continue
        lat.append(1e3 * (time.perf_counter() - t0))
        if status != 200:
            out["not_ok"] = out.get("not_ok", 0) + 1


async def run_window(bench: Bench, viewer: LiveViewer, n: int, warm_up_s: float,
                     window_s: float, max_estops: int, seed: int) -> dict[str, Any]:  # fmt: skip
    """N closed-loop clients for one window, with the probes and e-stops during it."""
    cfg = {"clients": n, "port": bench.svc.port, "token": bench.clinic.token,
           "warm_up_s": warm_up_s, "window_s": window_s, "seed": seed, "ids": bench.ids()}
    proc = await asyncio.create_subprocess_exec(
        sys.executable, str(Path(__file__).resolve()), "--worker", json.dumps(cfg),
        stdout=asyncio.subprocess.PIPE, preexec_fn=die_with_parent,
    )  # fmt: skip
    try:
        assert proc.stdout is not None
        line = await asyncio.wait_for(proc.stdout.readline(), 60.0)
        if not line:
            raise RuntimeError(f"the load worker for {n} clients did not start")
        ready = json.loads(line)
        t_start, t_end = float(ready["t_start"]), float(ready["t_end"])
        health: dict[str, Any] = {}
        stops: list[dict[str, Any]] = []
        cpu: dict[str, float] = {}
        estop_http = Http("127.0.0.1", bench.svc.port, bench.clinic.token)
        health_http = Http("127.0.0.1", bench.svc.port)

        async def account() -> None:
            await asyncio.sleep(max(0.0, t_start - time.time()))
            w0, s0, m0 = time.time(), cpu_s(bench.svc.proc.pid), time.process_time()
            await asyncio.sleep(max(0.0, t_end - time.time()))
            wall = time.time() - w0
            cpu.update(service=(cpu_s(bench.svc.proc.pid) - s0) / wall,
                       bench=(time.process_time() - m0) / wall, load=os.getloadavg()[0])

        try:
            await asyncio.gather(
                account(), health_probe(health_http, t_start, t_end, health),
                estops(bench, estop_http, t_start, t_end, max_estops, stops),
            )  # fmt: skip
        finally:
            estop_http.close()
            health_http.close()
        rest = await asyncio.wait_for(proc.stdout.read(), ANSWER_TIMEOUT_S + 60.0)
        await asyncio.wait_for(proc.wait(), 10.0)
        result = json.loads(rest.decode().strip().splitlines()[-1])
    finally:
        if proc.returncode is None:
            proc.kill()
            await proc.wait()
    await asyncio.to_thread(bench.poll_live)
    result.update(
        n=n, health_ms=health.get("latencies_ms", []),
        health_unanswered=health.get("unanswered", 0), health_not_ok=health.get("not_ok", 0),
        estops=stops, live_min=min_bucket(viewer.arrivals, t_start, t_end),
        service_cpu=cpu.get("service", math.nan), bench_cpu=cpu.get("bench", math.nan),
        load=cpu.get("load", math.nan),
    )  # fmt: skip
    return result


def stored_fraction(bench: Bench, database_url: str) -> dict[str, Any]:
    """Stop the live session; the stored samples of every live session up to the session
    time of the runner's last live view over the samples it reported then (module doc)."""
    import sqlalchemy as sa

    from app.db.models import TelemetryChunk
    from app.sessions.telemetry import decode_block

    c = bench.clinic
    bench.poll_live()
    base = f"/patients/{c.pid}/sessions/{bench.live_sid}"
    c.http.post(f"{base}/stop", json={"note": "load bench"})
    for _ in range(300):
        if bench.session(bench.live_sid)["state"] in ("completed", "aborted"):
            break
        time.sleep(0.1)
    out: dict[str, Any] = {"reported": 0, "stored": 0, "stored_total": 0, "chunks": 0,
                           "write_failures": 0, "gaps": 0, "max_gap_s": 0.0, "ended": []}
    engine = sa.create_engine(database_url)
    try:
        for live in bench.live:
            status = live["status"]
            with engine.connect() as db:
                rows = db.execute(
                    sa.select(TelemetryChunk.t_start_s, TelemetryChunk.payload)
                    .where(TelemetryChunk.session_id == live["sid"])
                    .order_by(TelemetryChunk.seq)
                ).all()
            times = sorted(t for t0, payload in rows
                           for t in decode_block(payload, t0).t_s.tolist())  # fmt: skip
            reported, t_s = int(status.get("samples") or 0), float(status.get("t_s") or 0.0)
            steps = [b - a for a, b in zip(times, times[1:], strict=False)]
            s = bench.session(live["sid"])
            out["reported"] += reported
            out["stored"] += min(reported, sum(1 for t in times if t <= t_s + 1e-6))
            out["stored_total"] += len(times)
            out["chunks"] += len(rows)
            out["write_failures"] += int(status.get("write_failures") or 0)
            out["gaps"] += sum(1 for d in steps if d > 0.15)
            out["max_gap_s"] = max(out["max_gap_s"], max(steps, default=0.0))
            out["ended"].append(f"session {live['sid']} {s['state']}"
                                + (f" ({s['abort_reason']})" if s.get("abort_reason") else ""))
    finally:
        engine.dispose()
    out["fraction"] = out["stored"] / out["reported"] if out["reported"] else math.nan
    return out


def httpx_comparison(port: int, token: str, n: int = 300) -> dict[str, float]:
    """CPU ms per request of this client and of httpx.AsyncClient (keep-alive), ``n``
    sequential GET /patients/{pid}... each, on /health: the client's own cost."""
    import httpx

    async def mine() -> float:
        h = Http("127.0.0.1", port, token)
        await h.request("GET", "/api/v1/health")
        c0 = time.process_time()
        for _ in range(n):
            await h.request("GET", "/api/v1/health")
        h.close()
        return 1e3 * (time.process_time() - c0) / n

    async def theirs() -> float:
        async with httpx.AsyncClient(base_url=f"http://127.0.0.1:{port}",
                                     headers={"Authorization": f"Bearer {token}"}) as h:
            await h.get("/api/v1/health")
            c0 = time.process_time()
            for _ in range(n):
                await h.get("/api/v1/health")
            return 1e3 * (time.process_time() - c0) / n

    return {"mine_cpu_ms": asyncio.run(mine()), "httpx_cpu_ms": asyncio.run(theirs())}


def run_backend(name: str, database_url: str, folder: str, plan: dict[str, Any]) -> dict:
    """Every window on one backend; the backend's figures and rows."""
    svc = LoadService(folder, database_url)
    try:
        bench = Bench(svc)
        comparison = httpx_comparison(svc.port, bench.clinic.token) if plan["compare"] else {}

        async def windows() -> dict[str, Any]:
            http = Http("127.0.0.1", svc.port, bench.clinic.token)
            first = await estop_once(bench, http)  # warm-up; its session is the ended one
            http.close()
            if not first.get("session"):
                raise RuntimeError(f"the e-stop session could not run: {first['note']}")
            bench.ended_sid = int(first["session"])
            viewer = await LiveViewer(bench.ws_url(bench.live_sid), bench.clinic.token).start()
            rows = []
            dropped = 0
            try:
                for rep in range(plan["repeats"]):
                    # Every other repeat in reverse (20..500, then 500..20): the service's
                    # work per request drifts during a run (each e-stop adds an aborted
                    # session, with its summary, to the listed patient's page of 20), so a
                    # fixed order would compare 20 clients early with 200 clients later.
                    for n in CONCURRENCY if rep % 2 == 0 else CONCURRENCY[::-1]:
                        if viewer.ended:  # the live session ended: a new one for the rest
                            dropped += viewer.dropped
                            await viewer.close()
                            await asyncio.to_thread(bench.start_live)
                            viewer = await LiveViewer(bench.ws_url(bench.live_sid),
                                                      bench.clinic.token).start()  # fmt: skip
                            await asyncio.sleep(1.0)
                        r = await run_window(bench, viewer, n, plan["warm_up_s"],
                                             plan["window_s"], plan["estops"],
                                             seed=rep * 10 + n)  # fmt: skip
                        r["live_note"] = None
                        if viewer.ended:
                            s = await asyncio.to_thread(bench.session, bench.live_sid)
                            r["live_note"] = (f"live session {bench.live_sid} ended: "
                                              f"{s['state']} ({s.get('abort_reason')}), "
                                              f"stream {viewer.ended}")  # fmt: skip
                        rows.append(r)
                        stops = [round(e["seen_ms"]) if e["seen_ms"] else e["note"]
                                 for e in r["estops"]]  # fmt: skip
                        print(f"[{name}] {n} clients (repeat {rep + 1}): {r['rps']:.0f} req/s, "
                              f"p99 {r['p99_ms']:.0f} ms, {r['timeouts']} timeouts, live min "
                              f"{r['live_min']}/s, health p99 "
                              f"{percentile(r['health_ms'], 99):.0f} ms, e-stops {stops}",
                              file=sys.stderr, flush=True)  # fmt: skip
            finally:
                live_viewer = {"dropped": dropped + viewer.dropped, "ended": viewer.ended,
                               "sessions": len(bench.live)}
                await viewer.close()
            return {"rows": rows, "viewer": live_viewer}

        got = asyncio.run(windows())
        stored = stored_fraction(bench, database_url)
    except Exception:
        print(f"the service's log ends with:\n{svc.log_tail()}", file=sys.stderr)
        raise
    finally:
        svc.close()
    return {"name": name, **got, "stored": stored, "comparison": comparison,
            "figures": backend_figures(got["rows"], stored)}  # fmt: skip


def percentile(values: list[float], q: float) -> float:
    vals = sorted(v if not math.isnan(v) else math.inf for v in values)
    return quantile(vals, q / 100.0) if vals else math.nan


def estop_ms(e: dict[str, Any]) -> float:
    return float(e["seen_ms"]) if e["seen_ms"] is not None else 1e3 * ESTOP_SEEN_TIMEOUT_S


def p99_of(estops: list[dict[str, Any]], key: str) -> float | None:
    """p99 of one timing of the e-stops (one without it counts as infinite); None: none."""
    if not estops:
        return None
    v = percentile([math.inf if e.get(key) is None else e[key] for e in estops], 99)
    return round(v, 1) if math.isfinite(v) else None


def backend_figures(rows: list[dict[str, Any]], stored: dict[str, Any]) -> dict[str, Any]:
    def rps(n: int) -> float:
        return statistics.median(r["rps"] for r in rows if r["n"] == n)

    fired = [e for r in rows for e in r["estops"] if e["fired"]]
    health = [v for r in rows for v in r["health_ms"]]
    lives = [r["live_min"] for r in rows if r["live_min"] is not None]
    return {
        "throughput_ratio_200_vs_20": round(rps(200) / rps(20), 3) if rps(20) > 0 else None,
        "timeouts_500_clients": sum(r["timeouts"] + r["failed"] for r in rows if r["n"] == 500),
        "live_rate_min_under_load": min(lives) if lives else None,
        "telemetry_stored_fraction_under_load": round(stored["fraction"], 4),
        "estop_p99_ms_under_load": round(percentile([estop_ms(e) for e in fired], 99), 1)
        if fired else None,
        "health_p99_ms_under_load": round(percentile(health, 99), 1),
        "rps": {str(n): round(rps(n), 1) for n in CONCURRENCY},
        "p99_ms": {str(n): round(statistics.median(r["p99_ms"] for r in rows if r["n"] == n), 1)
                   for n in CONCURRENCY},  # fmt: skip
        "estops": len(fired),
        "estops_not_seen": sum(1 for e in fired if e["seen_ms"] is None),
        "estop_http_p99_ms": p99_of(fired, "http_ms"),
        "estop_event_p99_ms": p99_of(fired, "event_ms"),
        "estops_not_2xx": sum(1 for e in fired if e["status"] != 200),
        "load_client_cpu_share": {str(n): round(statistics.median(
            r["cpu_share"] for r in rows if r["n"] == n), 3) for n in CONCURRENCY},
        "service_cpu_share": {str(n): round(statistics.median(
            r["service_cpu"] for r in rows if r["n"] == n), 3) for n in CONCURRENCY},
    }  # fmt: skip


# --- stall to safe (in-process) ---------------------------------------------------------------


def stall_part(repeats: int) -> dict[str, Any]:
    """The stall measurements in this process (see the module doc)."""
    import httpx

    from app.config import Settings
    from app.main import create_app
    from tests.app.live_server import ServerThread

    with tempfile.TemporaryDirectory(prefix="exohand-load-stall-") as folder:
        settings = Settings(database_url=f"sqlite:///{folder}/stall.db", argon2_time_cost=1,
                            argon2_memory_cost_kib=8, warm_emulator=False)  # fmt: skip
        app = create_app(settings)
        with ServerThread(app) as server:

            class Svc:
                base = f"{server.base}/api/v1"

                @staticmethod
                def token(who: str) -> str:
                    r = httpx.post(f"{Svc.base}/auth/login", json={
                        "email": f"{who}@exohand.local", "password": PASSWORD})  # fmt: skip
                    r.raise_for_status()
                    return str(r.json()["access_token"])

            clinic = Clinic(Svc(), Boards())  # type: ignore[arg-type]
            devices = check(clinic.admin.get("/devices"))["items"]
            device_id = next(d["id"] for d in devices
                             if d["connection_url"].startswith("emulator://"))  # fmt: skip
            manager = app.state.sessions
            results: dict[str, list[float | None]] = {"loop": [], "runner": [], "estop": []}
            notes: list[str] = []
            for _ in range(repeats):
                for kind in results:
                    ms, note = stall_once(clinic, manager, device_id, kind)
                    results[kind].append(ms)
                    if note:
                        notes.append(f"{kind}: {note}")
                    print(f"[stall] {kind}: "
                          f"{'never' if ms is None else f'{ms:.0f} ms'} {note}",
                          file=sys.stderr, flush=True)  # fmt: skip
    return {"results": results, "notes": notes}


def stall_once(clinic: Any, manager: Any, device_id: int, kind: str) -> tuple[float | None, str]:
    """One stall of ``kind`` (``loop`` or ``runner``; ``estop``: an e-stop request instead,
    the reference) on a fresh session: ms from the stall's start to the first sample with
    every driven finger at PWM 0 (None: not within the bound), and a note."""
    sid = check(clinic.http.post(f"/patients/{clinic.pid}/sessions", json={
        "prescription_id": clinic.rx, "device_id": device_id}), 201)["id"]  # fmt: skip
    check(clinic.http.post(f"/patients/{clinic.pid}/sessions/{sid}/start", json={}))
    runner = manager.runner(sid)
    channels = sorted(runner.channels.values())
    conn = manager.hub.connection(device_id)
    samples: list[tuple[float, bool, bool]] = []  # (perf time, all at 0, all driven)
    lock = threading.Lock()

    def on_sample(s: Any) -> None:
        p = [s.fingers[ch].raw.pwm for ch in channels]
        with lock:
            samples.append((time.perf_counter(), all(v == 0 for v in p),
                            all(v != 0 for v in p)))  # fmt: skip

    unsubscribe = conn.device.subscribe(on_sample)
    note = ""
    stall_at: list[float] = []
    try:
        deadline = time.monotonic() + 10.0  # wait for the fingers to be driven
        while time.monotonic() < deadline:
            with lock:
                if samples and samples[-1][2]:
                    break
            time.sleep(0.01)
        else:
            note = "fingers not all driven before the stall"

        def stall() -> None:
            stall_at.append(time.perf_counter())
            time.sleep(STALL_S)

        if kind == "loop":
            manager.loop.call_soon_threadsafe(stall)
        elif kind == "estop":  # the reference: an e-stop request, no stall, no load
            stall_at.append(time.perf_counter())
            check(clinic.http.post(f"/patients/{clinic.pid}/sessions/{sid}/estop"))
        else:
            program = runner.program
            step = program.step

            def stalled_step(*a: Any, **kw: Any) -> Any:
                program.step = step  # once
                stall()
                return step(*a, **kw)

            program.step = stalled_step
        t_req = time.perf_counter()
        found: float | None = None
        while time.perf_counter() < t_req + STALL_BOUND_S + 1.0 and found is None:
            time.sleep(0.01)
            if not stall_at:
                continue
            with lock:
                found = next((t for t, zero, _ in samples
                              if t >= stall_at[0] and zero), None)  # fmt: skip
            if time.perf_counter() > stall_at[0] + STALL_BOUND_S:
                break
        if not stall_at:
            note += " the stall never began"
            return None, note.strip()
        if found is not None and found - stall_at[0] > STALL_BOUND_S:
            found = None
        state = check(clinic.http.get(f"/patients/{clinic.pid}/sessions/{sid}"))
        if state["state"] != "running":
            note += f" session {state['state']}: {state.get('abort_reason')}"
        return (None if found is None else 1e3 * (found - stall_at[0])), note.strip()
    finally:
        unsubscribe()
        r = manager.runner(sid)
        if r is not None:
            from app.sessions.runner import Request

            r.request(Request("abort", None, "load bench stall cleanup"))
            r.ended.wait(10.0)
        time.sleep(0.5)


def stall_figures(stall: dict[str, Any]) -> dict[str, Any]:
    """Per kind the median ms (a repeat not safe within the bound counts as the bound) and
    how many were never safe; ``stall_to_safe_ms`` the larger of loop and runner."""
    out: dict[str, Any] = {}
    bound = 1e3 * STALL_BOUND_S
    for kind, values in stall["results"].items():
        vals = [bound if v is None else v for v in values]
        out[f"{kind}_to_safe_ms"] = round(statistics.median(vals), 1) if vals else None
        out[f"{kind}_never"] = sum(1 for v in values if v is None)
        out[f"{kind}_ms"] = [None if v is None else round(v, 1) for v in values]
    out["stall_to_safe_ms"] = max(out["loop_to_safe_ms"], out["runner_to_safe_ms"])
    out["notes"] = stall["notes"]
    return out


def run_stall_child(repeats: int) -> dict[str, Any]:
    """The stall part in a child process (its threads and emulators die with it)."""
    proc = subprocess.run(
        [sys.executable, str(Path(__file__).resolve()), "--stall-worker", str(repeats)],
        stdout=subprocess.PIPE, text=True, timeout=120 + 30 * repeats,
        preexec_fn=die_with_parent,
    )  # fmt: skip
    lines = proc.stdout.strip().splitlines()
    if proc.returncode != 0 or not lines:
        raise RuntimeError(f"the stall part failed (exit {proc.returncode})")
    return dict(json.loads(lines[-1]))


# --- report ----------------------------------------------------------------------------------


def print_backend(b: dict[str, Any]) -> None:
    print(f"{b['name']}: closed-loop clients (window {b['rows'][0]['window_s']:.0f} s each)")
    print(f"{'N':>4} {'req/s':>7} {'p50 ms':>8} {'p99 ms':>8} {'2xx':>6} {'4xx':>5} "
          f"{'503':>5} {'5xx':>5} {'t/o':>4} {'fail':>4} {'live min':>8} {'health p99':>10} "
          f"{'e-stop ms (http ms)':>24} {'client':>7} {'svc':>5} {'load':>5}")  # fmt: skip
    for r in b["rows"]:
        st = r["statuses"]
        stops = ", ".join(
            (f"{e['seen_ms']:.0f}" if e["seen_ms"] is not None else "never")
            + (f" ({e['http_ms']:.0f})" if e["http_ms"] is not None else "")
            for e in r["estops"] if e["fired"]
        ) or "-"  # fmt: skip
        print(f"{r['n']:>4} {r['rps']:>7.1f} {r['p50_ms']:>8.1f} {r['p99_ms']:>8.1f} "
              f"{st.get('2xx', 0):>6} {st.get('4xx', 0):>5} {st.get('503', 0):>5} "
              f"{st.get('5xx', 0):>5} {r['timeouts']:>4} {r['failed']:>4} "
              f"{r['live_min'] if r['live_min'] is not None else '-':>8} "
              f"{percentile(r['health_ms'], 99):>10.1f} {stops:>24} "
              f"{100 * r['cpu_share']:>6.0f}% {100 * r['service_cpu']:>4.0f}% "
              f"{r['load']:>5.1f}")  # fmt: skip
        for e in r["estops"]:
            if e["fired"]:
                print("     e-stop: " + "; ".join(
                    f"{label} {e[key]:.0f} ms" if e.get(key) is not None else f"{label} -"
                    for label, key in (("PWM 0 in telemetry", "seen_ms"), ("HTTP answer",
                                       "http_ms"), ("estop event", "event_ms"),
                                       ("stream closed", "closed_ms")))
                    + f"; status {e['status']}" + (f"; {e['note']}" if e["note"] else ""))
            else:
                print(f"     e-stop not fired: {e['note']}")
        if r.get("live_note"):
            print(f"     {r['live_note']}")
        for ex in r["examples"]:
            print(f"     no answer: {ex}")
        if st.get("503"):
            print(f"     503 with Retry-After: {r['retry_after_503']} of {st['503']}")
    s = b["stored"]
    print(f"  live sessions ({b['viewer']['sessions']}): {s['stored']} of {s['reported']} "
          f"reported samples stored ({s['stored_total']} in all, {s['chunks']} chunks, "
          f"{s['gaps']} gaps > 0.15 s, longest {s['max_gap_s']:.2f} s, "
          f"{s['write_failures']} write failures); viewers dropped {b['viewer']['dropped']}")
    for line in s["ended"]:
        print(f"    {line}")
    if b["comparison"]:
        c = b["comparison"]
        print(f"  client CPU per request (GET /health, one at a time): this client "
              f"{c['mine_cpu_ms']:.2f} ms, httpx.AsyncClient {c['httpx_cpu_ms']:.2f} ms")
    print()


def main() -> None:
    if "--worker" in sys.argv:
        run_worker()
        return
    if "--stall-worker" in sys.argv:
        repeats = int(sys.argv[sys.argv.index("--stall-worker") + 1])
        print(json.dumps(stall_part(repeats)), flush=True)
        return
    from _common import emit, print_table

    def terminated(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt(f"signal {signum}")  # the cleanup of every part runs

    signal.signal(signal.SIGTERM, terminated)
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="SQLite only, short windows (< 60 s)")
    ap.add_argument("--only", choices=["sqlite", "postgresql", "stall"],
                    help="one part only (the other keys are null)")  # fmt: skip
    ap.add_argument("--window", type=float, default=None, help="window length, s")
    args = ap.parse_args()
    plan = {"repeats": 1 if args.quick else 2, "window_s": args.window or (3.0 if args.quick
            else 15.0), "warm_up_s": 1.0 if args.quick else 2.0,
            "estops": 1 if args.quick else 3, "compare": not args.quick}  # fmt: skip
    backends: list[dict[str, Any]] = []
    pg_note: str | None = None
    stall: dict[str, Any] | None = None
    with tempfile.TemporaryDirectory(prefix="exohand-load-") as folder:
        if args.only in (None, "stall"):
            stall = run_stall_child(1 if args.quick else 3)
        if args.only in (None, "sqlite"):
            backends.append(run_backend("sqlite", f"sqlite:///{folder}/load.db", folder, plan))
        if args.only == "postgresql" or (args.only is None and not args.quick):
            pg_note = pg_unreachable()
            if pg_note is None:
                db = PgDatabase()
                try:
                    backends.append(run_backend("postgresql", db.url, folder, plan))
                finally:
                    db.drop()
        elif args.quick and args.only is None:
            pg_note = "not run (--quick)"
    for b in backends:
        print_backend(b)
    stall_fig = stall_figures(stall) if stall else {}
    rows = [("load average (1 min) at the end", f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} "
             "CPUs")]  # fmt: skip
    if pg_note:
        rows.append(("PostgreSQL", pg_note))
    if stall:
        for kind, label in (("loop", "event loop stalled 1 s -> PWM 0"),
                            ("runner", "session runner stalled 1 s -> PWM 0"),
                            ("estop", "e-stop request -> PWM 0 (in-process, no load)")):
            vals = stall["results"][kind]
            rows.append((label, ", ".join(f"never ({STALL_BOUND_S:g} s)" if v is None
                                          else f"{v:.0f} ms" for v in vals)))  # fmt: skip
        for note in stall["notes"]:
            rows.append(("  stall note", note))
    print_table(rows)
    emit(summary(backends, stall_fig, pg_note, args.quick))


FIGURES = ("throughput_ratio_200_vs_20", "timeouts_500_clients", "live_rate_min_under_load",
           "telemetry_stored_fraction_under_load", "estop_p99_ms_under_load",
           "health_p99_ms_under_load", "stall_to_safe_ms")  # fmt: skip


def summary(backends: list[dict[str, Any]], stall_fig: dict[str, Any], pg_note: str | None,
            quick: bool) -> dict[str, Any]:  # fmt: skip
    """The last line: the figures, worst over the backends measured, then the backends' own
    figures, the stall part's details and the run's conditions under other keys."""
    figures: dict[str, Any] = dict.fromkeys(FIGURES)
    per = [b["figures"] for b in backends]

    def worst(key: str, pick: Any) -> Any:
        vals = [f[key] for f in per if f[key] is not None]
        return pick(vals) if vals else None

    if per:
        figures.update(
            throughput_ratio_200_vs_20=worst("throughput_ratio_200_vs_20", min),
            timeouts_500_clients=worst("timeouts_500_clients", sum),
            live_rate_min_under_load=worst("live_rate_min_under_load", min),
            telemetry_stored_fraction_under_load=worst("telemetry_stored_fraction_under_load",
                                                       min),
            estop_p99_ms_under_load=worst("estop_p99_ms_under_load", max),
            health_p99_ms_under_load=worst("health_p99_ms_under_load", max),
        )  # fmt: skip
    figures["stall_to_safe_ms"] = stall_fig.get("stall_to_safe_ms")
    for b in backends:
        figures[b["name"]] = b["figures"]
    if pg_note:
        figures["postgresql"] = {"skipped": pg_note}
    if stall_fig:
        figures["stall"] = {k: v for k, v in stall_fig.items() if k != "stall_to_safe_ms"}
    figures["run"] = {"quick": quick, "load_average_1min": round(os.getloadavg()[0], 1),
                      "cpus": os.cpu_count(), "backends": [b["name"] for b in backends]}
    return finite(figures)


def finite(obj: Any) -> Any:
    """``obj`` with every NaN or infinite float as None (the last line is strict JSON)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [finite(v) for v in obj]
    return obj


if __name__ == "__main__":
    main()
