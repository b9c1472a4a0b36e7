"""UI benchmark (issue 6): telemetry sample leaving the device driver -> its point drawn.

A real ``exohand serve`` (temporary SQLite, emulated device) runs a passive session on every
finger that has linkage geometry; 1 and then 10 viewers (tabs of Debian's headless
Chromium) show the therapist's live page. The runner stamps each telemetry message with the
wall clock at which the driver handed the sample over (``wall_s``, ``time.time()``); the page
records, for every sample, the wall clock after the animation frame that first drew it has
run uPlot's drawing (``web/static/js/live/model.js``). Same machine, same clock.

Figures: p50 and p99 of that latency over every sample of every viewer, per run; the
median over repeated runs is reported. Targets: p99 <= 150 ms (1 viewer), <= 250 ms (10).

Usage: ``python bench/ui.py [--quick]``; the last line is JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

BENCH_DIR = Path(__file__).resolve().parent
sys.path[:] = (
    [str(BENCH_DIR.parent)]
    + [p for p in sys.path if Path(p or ".").resolve() != BENCH_DIR]
    + [str(BENCH_DIR)]
)
from _common import emit, print_table  # noqa: E402
from playwright.sync_api import Browser, sync_playwright  # noqa: E402

from device.geometry import FINGERS, load_finger  # noqa: E402
from tests.e2e.conftest import (  # noqa: E402
    CHROMIUM,
    CHROMIUM_ARGS,
    Service,
    start_service,
    stop_service,
    wait_js,
)

PATIENT_ID = 1  # the demo patient (limits on every finger)
DEVICE_ID = 1  # the demo emulated device
WARM_UP_S = 1.0  # samples of the first second are left out (connection, first layout)
# Each viewer stands for a therapist's own screen: a foreground page. Chromium would treat
# all but one page of one browser as background tabs (lower CPU priority, throttled timers).
FOREGROUND_ARGS = [
    "--disable-renderer-backgrounding",
    "--disable-background-timer-throttling",
    "--disable-backgrounding-occluded-windows",
]


CLK_TCK = os.sysconf("SC_CLK_TCK")
PAGE_METRICS = ("TaskDuration", "ScriptDuration", "LayoutDuration", "RecalcStyleDuration")


def _descendants(root: int) -> list[int]:
    """Pids of every live process under ``root`` (from /proc; Linux)."""
    children: dict[int, list[int]] = {}
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as f:
                ppid = int(f.read().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue
        children.setdefault(ppid, []).append(int(d))
    out, todo = [], [root]
    while todo:
        pid = todo.pop()
        for c in children.get(pid, []):
            out.append(c)
            todo.append(c)
    return out


def _role(pid: int) -> str | None:
    """'service', 'renderer', 'browser' (browser, GPU/viz, network, other helpers) or None
    (the Playwright driver itself, not part of what is measured)."""
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            cmd = f.read().replace(b"\0", b" ")  # Chromium rewrites its own title
    except OSError:
        return None
    if b"app.entry" in cmd:
        return "service"
    if b"chromium" not in cmd.split(b" ", 1)[0]:
        return None
    return "renderer" if b"--type=renderer" in cmd else "browser"


def cpu_by_role() -> dict[str, float]:
    """CPU seconds (user + system) so far of the service and of Chromium's processes under
    this bench process, by role; a process that exits between two readings is lost, so the
    readings are taken while every viewer's page is open."""
    out = {"service": 0.0, "renderer": 0.0, "browser": 0.0}
    for pid in _descendants(os.getpid()):
        role = _role(pid)
        if role is None:
            continue
        try:
            with open(f"/proc/{pid}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        out[role] += (int(fields[11]) + int(fields[12])) / CLK_TCK  # utime, stime
    return out


def page_metrics(cdp) -> dict[str, float]:  # type: ignore[no-untyped-def]
    """Chromium's main-thread counters of one page (CDP Performance.getMetrics), s."""
    got = {m["name"]: m["value"] for m in cdp.send("Performance.getMetrics")["metrics"]}
    return {k: float(got.get(k, 0.0)) for k in PAGE_METRICS}


class SessionEndedEarlyError(RuntimeError):
    """The device or the runner ended the measured session (e.g. the board's host watchdog
    when the machine is starved of CPU): the run is reported and repeated."""


def fingers_with_geometry() -> list[str]:
    out = []
    for f in FINGERS:
        try:
            load_finger(f)
        except FileNotFoundError:
            continue
        out.append(f)
    return out


def prepare(service: Service, token: str, fingers: list[str]) -> int:
    """A prescription moving ``fingers`` for a long time (the run is stopped by the bench)."""
    for f in fingers:
        g = load_finger(f)
        r = service.api(
            "POST",
            f"/patients/{PATIENT_ID}/finger-measurements",
            token,
            json={"finger": f, "proximal_mm": g.l_proximal, "middle_mm": g.l_middle},
        )
        r.raise_for_status()
    ramp = {
        "trajectory": "ramp",
        "from_stroke_mm": 10.0,
        "to_stroke_mm": 22.0,
        "speed_mm_s": 20.0,
        "hold_s": 0.2,
    }
    protocol = {
        "kind": "passive",
        "repetitions": 500,
        "sets": 1,
        "rest_between_sets_s": 0.0,
        "fingers": dict.fromkeys(fingers, ramp),
    }
    r = service.api(
        "POST",
        f"/patients/{PATIENT_ID}/prescriptions",
        token,
        json={"name": "bench", "protocol": protocol},
    )
    r.raise_for_status()
    return int(r.json()["id"])


def run(
    browser: Browser, service: Service, token: str, user: dict, rx_id: int, viewers: int,
    duration_s: float,
) -> dict[str, float]:  # fmt: skip
    """One session watched by ``viewers`` pages; latency percentiles over all samples, ms."""
    s = service.api(
        "POST",
        f"/patients/{PATIENT_ID}/sessions",
        token,
        json={"prescription_id": rx_id, "device_id": DEVICE_ID},
    ).json()
    contexts, pages = [], []
    for _ in range(viewers):  # one browser context (window) per viewer
        ctx = browser.new_context(viewport={"width": 1280, "height": 900})
        ctx.add_init_script(
            f"sessionStorage.setItem('exohand.token', {token!r});"
            f"sessionStorage.setItem('exohand.user', {json.dumps(user)!r});"
        )
        contexts.append(ctx)
        page = ctx.new_page()
        page.goto(f"{service.url}/#/patients/{PATIENT_ID}/sessions/{s['id']}")
        wait_js(page, "window.exohandLive && window.exohandLive.stream.ws !== null", 20)
        pages.append(page)
    cdps = []
    for page in pages:
        wait_js(page, "window.exohandLive.stream.ws.readyState === 1", 20)
        cdp = page.context.new_cdp_session(page)
        cdp.send("Performance.enable")
        cdps.append(cdp)
    deadline = time.monotonic() + 30.0
    while True:  # after a stop the fingers RETREAT to the open pose; the board refuses a new
        # configuration until they are done (answered 409), so the next run waits for that
        r = service.api("POST", f"/patients/{PATIENT_ID}/sessions/{s['id']}/start", token, json={})
        if r.status_code == 200:
            break
        if r.status_code != 409 or time.monotonic() > deadline:
            raise RuntimeError(f"session {s['id']} did not start: {r.status_code} {r.text}")
        time.sleep(0.5)
    time.sleep(WARM_UP_S)
    cpu0, m0, t0 = cpu_by_role(), [page_metrics(c) for c in cdps], time.monotonic()
    time.sleep(duration_s)
    cpu1, m1, wall = cpu_by_role(), [page_metrics(c) for c in cdps], time.monotonic() - t0
    service.api("POST", f"/patients/{PATIENT_ID}/sessions/{s['id']}/stop", token, json={})
    deadline = time.monotonic() + 20.0
    while service.api("GET", f"/patients/{PATIENT_ID}/sessions/{s['id']}/live", token).json()[
        "live"
    ]:  # the device is free again only once the runner has let go of it
        if time.monotonic() > deadline:
            raise RuntimeError(f"session {s['id']} did not end after the stop")
        time.sleep(0.1)
    skip = int(WARM_UP_S * 20)
    lat: list[float] = []
    received = dropped = frames = coalesced = 0
    draw_ms = 0.0
    for page in pages:
        lat += page.evaluate("window.exohandLive.model.drawLatencies()")[skip:]
        q = page.evaluate("window.exohandLive.model.quality()")
        received += int(q["samples"])
        dropped += int(q["droppedByServer"])
        frames += int(page.evaluate("window.exohandLive.loop.frames"))
        coalesced += int(page.evaluate("window.exohandLive.loop.coalescedFrames"))
        draw_ms += float(page.evaluate("window.exohandLive.loop.drawMs"))
    for ctx in contexts:
        ctx.close()
    expected = viewers * duration_s * 20
    if received < 0.8 * expected:
        events = service.api(
            "GET", f"/patients/{PATIENT_ID}/sessions/{s['id']}/events", token
        ).json()["items"]
        raise SessionEndedEarlyError(
            f"only {received} of ~{expected:.0f} samples reached the viewers; the session's "
            f"events: {[(e['t_s'], e['kind'], e['message']) for e in events][-5:]}"
        )
    a = np.asarray(lat)
    per_viewer_min = 60.0 / (viewers * wall)
    main_thread = {k: sum(b[k] - a_[k] for a_, b in zip(m0, m1, strict=True)) for k in PAGE_METRICS}
    return {
        "cpu_s_per_viewer_min_renderer": (cpu1["renderer"] - cpu0["renderer"]) * per_viewer_min,
        "cpu_s_per_viewer_min_browser": (cpu1["browser"] - cpu0["browser"]) * per_viewer_min,
        "cpu_s_per_min_service": (cpu1["service"] - cpu0["service"]) * 60.0 / wall,
        "task_s_per_viewer_min": main_thread["TaskDuration"] * per_viewer_min,
        "script_s_per_viewer_min": main_thread["ScriptDuration"] * per_viewer_min,
        "layout_style_s_per_viewer_min": (
            main_thread["LayoutDuration"] + main_thread["RecalcStyleDuration"]
        ) * per_viewer_min,
        "load_1min": os.getloadavg()[0],
        "p50": float(np.percentile(a, 50)),
        "p99": float(np.percentile(a, 99)),
        "max": float(a.max()),
        "samples": float(a.size),
        "received": float(received),
        "dropped": float(dropped),
        "draw_ms_per_frame": draw_ms / max(frames, 1),
        "coalesced_share": coalesced / max(frames, 1),
        "frames_per_s_per_viewer": frames / (viewers * (duration_s + WARM_UP_S)),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one short run per configuration")
    args = ap.parse_args()
    repeats, duration_s = (1, 6.0) if args.quick else (3, 20.0)
    fingers = fingers_with_geometry()
    results: dict[int, list[dict[str, float]]] = {1: [], 10: []}
    failed: list[str] = []
    with tempfile.TemporaryDirectory() as tmp:
        service = start_service(Path(tmp))
        try:
            token = service.token("therapist@exohand.local")
            user = service.api("GET", "/auth/me", token).json()
            rx_id = prepare(service, token, fingers)
            with sync_playwright() as p:
                browser = p.chromium.launch(
                    executable_path=str(CHROMIUM), args=CHROMIUM_ARGS + FOREGROUND_ARGS
                )
                for viewers in (1, 10):
                    attempts = 0
                    while len(results[viewers]) < repeats:
                        attempts += 1
                        try:
                            results[viewers].append(
                                run(browser, service, token, user, rx_id, viewers, duration_s)
                            )
                        except SessionEndedEarlyError as err:
                            failed.append(f"{viewers} viewer(s): {err}")
                            if attempts >= 2 * repeats:
                                raise
                browser.close()
        finally:
            stop_service(service)

    def med(viewers: int, key: str) -> float:
        return statistics.median(r[key] for r in results[viewers])

    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    rows = [("fingers streamed", ", ".join(fingers)), ("runs per configuration", str(repeats))]
    rows.append(("load average at the end (1, 5, 15 min; 2 cores)", load))
    rows.append(("seconds measured per run", f"{duration_s:g}"))
    for v in (1, 10):
        rows += [
            (f"{v} viewer(s): p50 / p99 / max ms (median of runs)",
             f"{med(v, 'p50'):.1f} / {med(v, 'p99'):.1f} / {med(v, 'max'):.1f}"),
            (f"{v} viewer(s): samples drawn, dropped by the server",
             f"{med(v, 'samples'):.0f}, {med(v, 'dropped'):.0f}"),
            (f"{v} viewer(s): main-thread draw time per frame, ms",
             f"{med(v, 'draw_ms_per_frame'):.1f}"),
            (f"{v} viewer(s): frames per s per viewer, share drawn coalesced (100 ms)",
             f"{med(v, 'frames_per_s_per_viewer'):.1f}, {med(v, 'coalesced_share'):.2f}"),
            (f"{v} viewer(s): CPU s per viewer-minute: renderer / browser+GPU share",
             f"{med(v, 'cpu_s_per_viewer_min_renderer'):.2f} / "
             f"{med(v, 'cpu_s_per_viewer_min_browser'):.2f}"),
            (f"{v} viewer(s): page main thread s per viewer-minute: tasks / script / layout+style",
             f"{med(v, 'task_s_per_viewer_min'):.2f} / {med(v, 'script_s_per_viewer_min'):.2f} / "
             f"{med(v, 'layout_style_s_per_viewer_min'):.2f}"),
            (f"{v} viewer(s): service CPU s per minute", f"{med(v, 'cpu_s_per_min_service'):.2f}"),
            (f"{v} viewer(s): 1-min load average during the runs (median)",
             f"{med(v, 'load_1min'):.1f}"),
        ]  # fmt: skip
    rows.append(("runs ended early by the device and repeated", str(len(failed))))
    rows += [("  ended early", f[:150]) for f in failed]
    rows.append(("targets", "p99 <= 150 ms (1 viewer), <= 250 ms (10 viewers)"))
    print_table(rows)
    emit(
        {
            "draw_latency_p50_ms_1_viewer": round(med(1, "p50"), 1),
            "draw_latency_p99_ms_1_viewer": round(med(1, "p99"), 1),
            "draw_latency_p50_ms_10_viewers": round(med(10, "p50"), 1),
            "draw_latency_p99_ms_10_viewers": round(med(10, "p99"), 1),
            "cpu_s_per_viewer_min_1_viewer": round(
                med(1, "cpu_s_per_viewer_min_renderer") + med(1, "cpu_s_per_viewer_min_browser"), 2
            ),
            "cpu_s_per_viewer_min_10_viewers": round(
                med(10, "cpu_s_per_viewer_min_renderer") + med(10, "cpu_s_per_viewer_min_browser"),
                2,
            ),
            "fingers": len(fingers),
            "runs_ended_early": len(failed),
        }
    )


if __name__ == "__main__":
    main()
