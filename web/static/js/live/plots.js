// Live uPlot chart per finger: stroke and reference (mm, left axis), MCP and PIP (deg, right
// axis) and force (N, second right axis) over the last WINDOW_S seconds, the newest sample at
// the right edge (x: seconds before the newest sample).
//
// Axis text and grid lines are most of a full uPlot redraw's cost, and every scale here is
// fixed, so they are drawn once: a detached *frame* uPlot (same options, `drawOrder: ["axes"]`)
// renders them, and the shown uPlot (`drawOrder: ["series"]`, legend) starts each redraw by
// copying that image (`drawClear` hook) and then draws the five series. Its canvas is opaque
// (white), so the compositor copies it instead of blending it over the card. A card scrolled
// out of view is not redrawn (IntersectionObserver); it redraws its window when it comes back.
// Each frame hands uPlot views of the ring buffers (no per-sample allocation).
import { h } from "../dom.js";
import { WINDOW_S } from "./model.js";

const COLOURS = { stroke: "#1d4e89", ref: "#2f7d3b", force: "#8a5300", mcp: "#6b4f9a", pip: "#c0504d" };
const HEIGHT = 220; // px, the whole chart (frame) including axes and legend-free area
const SCALES = { x: { time: false, range: [-WINDOW_S, 0] }, mm: { range: [0, 50] }, deg: { range: [-10, 100] }, N: { range: [-20, 20] } };

function series(withLabels) {
  const s = (label, scale, stroke, width, dash) => ({ label: withLabels ? label : undefined, scale, stroke, width, dash });
  return [
    {},
    s("stroke (mm)", "mm", COLOURS.stroke, 2),
    // 1 px lines take the rasteriser's hairline path (measured ~0.25 ms less per redraw of a
    // plot than 1.5 px in software rendering); the measured stroke stays 2 px
    s("reference (mm)", "mm", COLOURS.ref, 1, [5, 4]),
    s("MCP (deg)", "deg", COLOURS.mcp, 1),
    s("PIP (deg)", "deg", COLOURS.pip, 1),
    s("force (N)", "N", COLOURS.force, 1),
  ];
}

/** `new uPlot(...)` whose canvas is opaque (no alpha channel: copied, never blended). */
function opaqueUPlot(opts, data, target) {
  const proto = HTMLCanvasElement.prototype;
  const getContext = proto.getContext;
  proto.getContext = function (type, attrs) {
    return getContext.call(this, type, { ...attrs, alpha: false });
  };
  try {
    return new uPlot(opts, data, target);
  } finally {
    proto.getContext = getContext;
  }
}

export class FingerPlots {
  constructor(holder, finger, ring, width = 440) {
    this.ring = ring;
    this.finger = finger;
    this.visible = true; // until the observer says otherwise
    this.onShow = () => {}; // set by the frame loop: redraw once the card is visible again
    this.drawnTotal = -1; // ring.total at the last redraw
    const card = h("section", { class: "finger-plot", "data-finger": finger, "aria-label": `${finger} finger live plot` });
    card.append(h("h3", {}, `${finger} finger`));
    holder.append(card);
    this.card = card;
    const axis = (scale, label, side, grid) => ({ scale, label, side, grid: { show: grid }, space: 40, size: 44 });
    const opts = (drawOrder) => ({
      width,
      height: HEIGHT,
      drawOrder,
      legend: { live: false },
      cursor: { show: false },
      scales: SCALES,
      axes: [{ space: 60, size: 30, values: (u, ticks) => ticks.map((t) => (t === 0 ? "now" : `${t} s`)) }, axis("mm", "mm", 3, true), axis("deg", "deg", 1, false), axis("N", "N", 1, false)],
      series: series(true),
    });
    const empty = [[], [], [], [], [], []];
    const frameOpts = opts(["axes"]);
    frameOpts.hooks = { draw: [() => this.plot && this.plot.redraw(false, false)] }; // copy them in
    this.plot = null;
    this.frame = new uPlot(frameOpts, empty); // never in the page: its canvas is the image
    const frameCanvas = this.frame.ctx.canvas;
    const live = opts(["series"]);
    live.hooks = {
      drawClear: [
        (u) => {
          u.ctx.fillStyle = "#fff";
          u.ctx.fillRect(0, 0, u.ctx.canvas.width, u.ctx.canvas.height);
          u.ctx.drawImage(frameCanvas, 0, 0);
        },
      ],
    };
    this.plot = opaqueUPlot(live, empty, card);
    this.x = new Float64Array(ring.capacity); // seconds before the newest sample
    this.observer = new IntersectionObserver((entries) => {
      const shown = entries[entries.length - 1].isIntersecting;
      if (shown && !this.visible) {
        this.visible = true;
        this.onShow();
      } else if (!shown) {
        this.visible = false;
      }
    });
    this.observer.observe(card);
  }

  /** Redraw when new samples arrived and the card is on screen; true if drawn. */
  draw() {
    const ring = this.ring;
    if (!this.visible || !ring.length || ring.total === this.drawnTotal) return false;
    this.drawnTotal = ring.total;
    const d = ring.ordered();
    const n = d.t.length;
    const newest = d.t[n - 1];
    const x = this.x;
    for (let i = 0; i < n; i += 1) x[i] = d.t[i] - newest;
    this.plot.setData([x.subarray(0, n), d.stroke, d.ref, d.mcp, d.pip, d.force]);
    return true;
  }

  destroy() {
    this.observer.disconnect();
    this.plot.destroy();
    this.frame.destroy();
  }
}
