"""How the live page spends its frames (``web/static/js/live/model.js``, ``plots.js``):
samples that arrive late (a machine short of CPU) make it redraw at most every 100 ms, every
sample still drawn; on time again, it redraws with every sample; a plot scrolled out of view
is not redrawn until it comes back, and then shows the samples it missed."""

from __future__ import annotations

import hashlib

from playwright.sync_api import Page

from tests.e2e.conftest import Service, wait_js
from tests.e2e.live_page import open_live

# `count` messages shaped like the runner's, one every 50 ms (20 Hz), stamped as if they had
# left the driver `lagS` seconds before they reached the page.
FEED = """async ([from, count, lagS]) => {
  const live = window.exohandLive;
  const names = ['index', 'middle', 'ring', 'little'];
  for (let k = from; k < from + count; k += 1) {
    const t = k / 20;
    const fingers = {};
    names.forEach((f, i) => {
      const s = 25 + 15 * Math.sin(2 * Math.PI * (t / 6 + i / 4));
      fingers[f] = {stroke_mm: s, q_B_deg: -120 + s / 3, force_n: Math.cos(t), pwm: 0.1,
                    mcp_deg: 1.4 * s, pip_deg: 1.1 * s, reference: s + 0.5,
                    mode: 'POSITION', fault: 'NONE'};
    });
    live.feed({type: 'telemetry', t_s: t, tick: k * 50, wall_s: Date.now() / 1000 - lagS,
               state: 'running', phase: 'exercise', repetitions: 0, fingers});
    await new Promise((r) => setTimeout(r, 50));
  }
  return live.model.samples;
}"""
LOOP = """(() => { const l = window.exohandLive.loop, m = window.exohandLive.model;
  return {frames: l.frames, interval: l.minIntervalMs, lag: l.lagMs, drawn: m.drawTotal,
          samples: m.samples}; })()"""


def canvas_hash(page: Page, finger: str) -> str:
    url = page.evaluate(
        f"document.querySelector('.finger-plot[data-finger={finger}] canvas').toDataURL()"
    )
    return hashlib.sha256(url.encode()).hexdigest()


def test_late_samples_are_coalesced_into_fewer_frames_and_all_drawn(page: Page, service: Service):
    open_live(page, service, "frames")
    wait_js(page, "window.exohandLive && window.exohandLive.loop !== null")
    page.evaluate(FEED, [0, 40, 0.0])
    on_time = page.evaluate(LOOP)
    assert on_time["interval"] == 0 and on_time["lag"] < 25, on_time
    page.evaluate(FEED, [40, 60, 0.3])  # 300 ms late: the machine is short of CPU
    page.wait_for_timeout(300)
    late = page.evaluate(LOOP)
    assert late["interval"] == 100, late
    assert late["drawn"] == late["samples"] == 100, "every late sample is still drawn"
    # once coalescing, two samples share a frame: fewer frames than samples
    assert late["frames"] - on_time["frames"] < 0.8 * 60, (on_time, late)
    lat = page.evaluate("window.exohandLive.model.drawLatencies()")
    assert min(lat[40:]) >= 300, "the latency counts from the driver, lag included"
    page.evaluate(FEED, [100, 120, 0.0])  # on time again
    page.wait_for_timeout(200)
    back = page.evaluate(LOOP)
    assert back["interval"] == 0, back
    assert back["drawn"] == back["samples"] == 220


def test_a_plot_out_of_view_is_redrawn_when_it_comes_back(page: Page, service: Service):
    open_live(page, service, "frames")
    wait_js(page, "window.exohandLive && window.exohandLive.loop !== null")
    little = page.locator(".finger-plot[data-finger=little]")
    assert not little.evaluate(
        "el => el.getBoundingClientRect().top < window.innerHeight"
    ), "the little finger's plot should start below the fold at 1280 x 900"
    page.evaluate(FEED, [0, 20, 0.0])
    index_before, little_before = canvas_hash(page, "index"), canvas_hash(page, "little")
    page.evaluate(FEED, [20, 20, 0.0])
    assert canvas_hash(page, "index") != index_before, "the visible plot redraws"
    assert canvas_hash(page, "little") == little_before, "the plot out of view is not redrawn"
    little.scroll_into_view_if_needed()
    page.wait_for_timeout(300)
    assert canvas_hash(page, "little") != little_before, "back in view, it shows what it missed"
    assert page.evaluate(LOOP)["drawn"] == 40
