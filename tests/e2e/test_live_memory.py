"""The live page over a long session: 10 minutes of 4-finger telemetry at 20 Hz fed at an
accelerated rate through the page's own message path; the JS heap after 10 minutes stays
within 2x of its value after 1 minute, and every sample is drawn."""

from __future__ import annotations

from playwright.sync_api import Page

from tests.e2e.conftest import Service, shot
from tests.e2e.live_page import open_live

RATE_HZ = 20
# Synthetic stream messages, shaped like the runner's (app/sessions/runner.py), fed
# `per_frame` at a time so that the page draws between batches as it would live.
FEED = """async ([fromS, toS, perFrame]) => {
  const live = window.exohandLive;
  const names = ['index', 'middle', 'ring', 'little'];
  const frame = () => new Promise((r) => requestAnimationFrame(r));
  for (let k = Math.round(fromS * 20); k < Math.round(toS * 20); k += 1) {
    const t = k / 20;
    const fingers = {};
    names.forEach((f, i) => {
      const s = 25 + 15 * Math.sin(2 * Math.PI * (t / 6 + i / 4));
      fingers[f] = {stroke_mm: s, q_B_deg: -120 + s / 3, force_n: Math.cos(t), pwm: 0.1,
                    mcp_deg: 1.4 * s, pip_deg: 1.1 * s, reference: s + 0.5,
                    mode: 'POSITION', fault: 'NONE'};
    });
    live.feed({type: 'telemetry', t_s: t, tick: k * 50, wall_s: Date.now() / 1000,
               state: 'running', phase: 'exercise', repetitions: Math.floor(t / 6), fingers});
    if (k % 150 === 0) live.feed({type: 'event', id: k, kind: 'repetition', priority: 'info',
                                  finger: null, t_s: t, message: `repetition ${k}`,
                                  data: {}, state: 'running'});
    if (k % perFrame === 0) await frame();
  }
  await frame();
  await frame();
  return live.model.samples;
}"""


def heap_mb(page: Page, cdp) -> float:  # type: ignore[no-untyped-def]
    cdp.send("HeapProfiler.collectGarbage")
    metrics = {m["name"]: m["value"] for m in cdp.send("Performance.getMetrics")["metrics"]}
    return metrics["JSHeapUsedSize"] / 1e6


def test_live_page_memory_is_flat_over_ten_simulated_minutes(page: Page, service: Service):
    open_live(page, service, "four")
    cdp = page.context.new_cdp_session(page)
    cdp.send("Performance.enable")
    n = page.evaluate(FEED, [0, 60, 8])
    assert n == 60 * RATE_HZ
    after_1 = heap_mb(page, cdp)
    frames_1 = page.evaluate("window.exohandLive.loop.frames")
    n = page.evaluate(FEED, [60, 600, 8])
    assert n == 600 * RATE_HZ
    after_10 = heap_mb(page, cdp)
    shot(page, "30-live-after-10-simulated-minutes")
    state = page.evaluate(
        """(() => { const m = window.exohandLive.model;
            return {ring: m.rings.index.length, cap: m.rings.index.capacity,
                    drawn: m.drawTotal, frames: window.exohandLive.loop.frames,
                    events: m.events.length}; })()"""
    )
    assert state["ring"] == state["cap"]  # the window is full, not growing
    assert state["drawn"] == 600 * RATE_HZ, "every sample reached a drawn frame"
    assert state["frames"] > frames_1
    assert state["events"] <= 200
    print(f"JS heap after 1 simulated min {after_1:.2f} MB, after 10: {after_10:.2f} MB")
    assert after_10 <= 2.0 * after_1, (after_1, after_10)
