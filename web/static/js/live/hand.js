// Animated drawing of the four fingers from the pose estimate (MCP, PIP), with a stroke
// gauge per finger showing the reference as a marked line: the target to follow.
// Phalanges as segments in a side view; the distal joint is drawn at 2/3 of the PIP angle
// (the usual DIP-PIP coupling; the device estimates MCP and PIP only). Lengths in mm.
import { s } from "../dom.js";

const DEFAULT_LENGTHS = {
  index: [45, 25, 18],
  middle: [50, 30, 20],
  ring: [47, 28, 19],
  little: [37, 21, 17],
};
const STROKE_MAX_MM = 50; // tab:properties_actuator
const PX = 1.6; // px per mm

const COL_W = 230; // drawing units per finger column
const HEIGHT = 260;

/** Phalanx end points (drawing units, y down) of one finger from its pose `v` (degrees at
 * the stream's edge), its `lengths` [proximal, middle, distal] mm and the MCP point `p0`. */
export function fingerPoints(lengths, v, p0) {
  const [lp, lm, ld] = lengths;
  const q1 = ((v.mcp_deg ?? 0) * Math.PI) / 180;
  const q2 = ((v.pip_deg ?? 0) * Math.PI) / 180;
  const q3 = (2 / 3) * q2;
  const p1 = { x: p0.x + lp * PX * Math.cos(q1), y: p0.y + lp * PX * Math.sin(q1) };
  const p2 = { x: p1.x + lm * PX * Math.cos(q1 + q2), y: p1.y + lm * PX * Math.sin(q1 + q2) };
  const p3 = { x: p2.x + ld * PX * Math.cos(q1 + q2 + q3), y: p2.y + ld * PX * Math.sin(q1 + q2 + q3) };
  return [p0, p1, p2, p3];
}

function gaugeFraction(strokeMm) {
  return Math.max(0, Math.min(1, strokeMm / STROKE_MAX_MM));
}

function readoutText(v) {
  return `MCP ${Math.round(v.mcp_deg ?? 0)}° PIP ${Math.round(v.pip_deg ?? 0)}°`;
}

/** Calls `onChange(visible)` when `el` enters or leaves the viewport. */
function watchVisibility(el, onChange) {
  const observer = new IntersectionObserver((entries) => onChange(entries[entries.length - 1].isIntersecting));
  observer.observe(el);
  return observer;
}

/** The patient's screen (SVG: large, its target line queried by the tests). */
export class HandView {
  /**
   * `lengths`: per finger [proximal, middle, distal] mm (defaults: typical adult values);
   * `big`: patient screen (thicker strokes, larger labels).
   */
  constructor(holder, model, { lengths = {}, big = false, fingers = model.fingers } = {}) {
    this.model = model;
    this.fingers = fingers;
    this.lengths = { ...DEFAULT_LENGTHS, ...lengths };
    const colW = COL_W;
    const width = colW * fingers.length;
    const height = HEIGHT;
    this.svg = s("svg", { viewBox: `0 0 ${width} ${height}`, class: big ? "target-view" : "hand-view", role: "img", "aria-label": "Live drawing of the fingers", style: `max-width: ${width * (big ? 1.6 : 1.1)}px` });
    this.items = fingers.map((finger, i) => {
      const x0 = i * colW + 20;
      const base = { x: x0 + 20, y: 90 };
      const g = s("g", { "data-finger": finger });
      const gaugeX = x0 + colW - 44;
      const gaugeTop = 40;
      const gaugeH = 180;
      g.append(
        s("line", { x1: base.x - 25, y1: base.y, x2: base.x, y2: base.y, stroke: "#e0b48a", "stroke-width": big ? 22 : 16, "stroke-linecap": "round" }),
        s("text", { x: x0, y: 24, "font-size": big ? 18 : 13, "font-weight": 700, fill: "#14202e" }, finger),
        s("rect", { x: gaugeX, y: gaugeTop, width: 14, height: gaugeH, fill: "#e1e5ea", rx: 4 }),
      );
      const finger_ = s("polyline", { fill: "none", stroke: "#d9a06b", "stroke-width": big ? 16 : 12, "stroke-linecap": "round", "stroke-linejoin": "round", points: "" });
      const joints = [0, 1, 2].map(() => s("circle", { r: big ? 5 : 4, fill: "#fff", stroke: "#14202e", "stroke-width": 1.5 }));
      const fill = s("rect", { x: gaugeX, width: 14, fill: "#1d4e89", rx: 4, y: gaugeTop + gaugeH, height: 0 });
      const target = s("line", { x1: gaugeX - 8, x2: gaugeX + 22, stroke: "#2f7d3b", "stroke-width": big ? 6 : 4, y1: gaugeTop, y2: gaugeTop, "data-role": "target" });
      const readout = s("text", { x: x0, y: 250, "font-size": big ? 16 : 12, fill: "#14202e" }, "");
      g.append(finger_, ...joints, fill, target, readout);
      this.svg.append(g);
      return { finger, base, finger_, joints, fill, target, readout, gaugeTop, gaugeH };
    });
    holder.append(this.svg);
    this.visible = true;
    this.onShow = () => {}; // set by the frame loop
    this.drawnSamples = -1;
    this.observer = watchVisibility(this.svg, (shown) => {
      if (shown && !this.visible) {
        this.visible = true;
        this.onShow();
      } else if (!shown) {
        this.visible = false;
      }
    });
  }

  destroy() {
    this.observer.disconnect();
  }

  gaugeY(item, strokeMm) {
    return item.gaugeTop + item.gaugeH * (1 - gaugeFraction(strokeMm));
  }

  /** Show the newest pose (once per new sample, only while on screen); true if drawn. */
  draw() {
    if (!this.visible || this.model.samples === this.drawnSamples) return false;
    this.drawnSamples = this.model.samples;
    for (const item of this.items) {
      const v = this.model.latest[item.finger];
      if (!v) continue;
      const [p0, p1, p2, p3] = fingerPoints(this.lengths[item.finger], v, item.base);
      item.finger_.setAttribute("points", `${p0.x},${p0.y} ${p1.x},${p1.y} ${p2.x},${p2.y} ${p3.x},${p3.y}`);
      [p0, p1, p2].forEach((p, k) => {
        item.joints[k].setAttribute("cx", p.x);
        item.joints[k].setAttribute("cy", p.y);
      });
      const y = this.gaugeY(item, v.stroke_mm);
      item.fill.setAttribute("y", y);
      item.fill.setAttribute("height", item.gaugeTop + item.gaugeH - y);
      const isStroke = v.mode === "POSITION";
      item.target.setAttribute("visibility", isStroke ? "visible" : "hidden");
      if (isStroke) {
        const ty = this.gaugeY(item, v.reference);
        item.target.setAttribute("y1", ty);
        item.target.setAttribute("y2", ty);
      }
      const text = readoutText(v);
      if (item.readout.textContent !== text) item.readout.textContent = text;
    }
    return true;
  }
}

/**
 * The therapist's live view: the same drawing on one 2D canvas. An SVG whose attributes change
 * 20 times a second costs style, layout, paint and tile raster every frame; the canvas is only
 * redrawn (its static parts, names and gauge tracks, are blitted from a canvas drawn once).
 */
export class HandCanvas {
  constructor(holder, model, { lengths = {}, fingers = model.fingers } = {}) {
    this.model = model;
    this.fingers = fingers;
    this.lengths = { ...DEFAULT_LENGTHS, ...lengths };
    this.units = { w: COL_W * fingers.length, h: HEIGHT };
    const cssW = Math.max(320, Math.min(this.units.w * 1.1, holder.clientWidth || this.units.w));
    const cssH = Math.round((cssW * this.units.h) / this.units.w);
    const dpr = window.devicePixelRatio || 1;
    this.scale = (cssW / this.units.w) * dpr;
    const canvas = (cls) => {
      const c = document.createElement("canvas");
      c.width = Math.round(cssW * dpr);
      c.height = Math.round(cssH * dpr);
      c.style.width = `${cssW}px`;
      c.style.height = `${cssH}px`;
      if (cls) c.className = cls;
      return c;
    };
    this.canvas = canvas("hand-view");
    this.canvas.setAttribute("role", "img");
    this.canvas.setAttribute("aria-label", "Live drawing of the fingers");
    this.ctx = this.canvas.getContext("2d", { alpha: false }); // opaque: copied, not blended
    this.items = fingers.map((finger, i) => {
      const x0 = i * COL_W + 20;
      return { finger, x0, base: { x: x0 + 20, y: 90 }, gaugeX: x0 + COL_W - 44, gaugeTop: 40, gaugeH: 180 };
    });
    this.background = canvas();
    this.drawBackground(this.background.getContext("2d"));
    holder.append(this.canvas);
    this.visible = true;
    this.onShow = () => {};
    this.drawnSamples = -1;
    this.observer = watchVisibility(this.canvas, (shown) => {
      if (shown && !this.visible) {
        this.visible = true;
        this.onShow();
      } else if (!shown) {
        this.visible = false;
      }
    });
    this.ctx.drawImage(this.background, 0, 0);
  }

  drawBackground(g) {
    g.fillStyle = "#fff";
    g.fillRect(0, 0, g.canvas.width, g.canvas.height);
    g.setTransform(this.scale, 0, 0, this.scale, 0, 0);
    g.lineCap = "round";
    for (const it of this.items) {
      g.strokeStyle = "#e0b48a";
      g.lineWidth = 16;
      g.beginPath();
      g.moveTo(it.base.x - 25, it.base.y);
      g.lineTo(it.base.x, it.base.y);
      g.stroke();
      g.fillStyle = "#14202e";
      g.font = "700 13px system-ui, sans-serif";
      g.fillText(it.finger, it.x0, 24);
      g.fillStyle = "#e1e5ea";
      g.fillRect(it.gaugeX, it.gaugeTop, 14, it.gaugeH);
    }
  }

  /** Show the newest pose (once per new sample, only while on screen); true if drawn. */
  draw() {
    if (!this.visible || this.model.samples === this.drawnSamples) return false;
    this.drawnSamples = this.model.samples;
    const g = this.ctx;
    g.setTransform(1, 0, 0, 1, 0, 0);
    g.drawImage(this.background, 0, 0); // opaque: covers the previous frame
    g.setTransform(this.scale, 0, 0, this.scale, 0, 0);
    g.lineCap = "round";
    g.lineJoin = "round";
    g.font = "12px system-ui, sans-serif";
    for (const it of this.items) {
      const v = this.model.latest[it.finger];
      if (!v) continue;
      const pts = fingerPoints(this.lengths[it.finger], v, it.base);
      g.strokeStyle = "#d9a06b";
      g.lineWidth = 12;
      g.beginPath();
      g.moveTo(pts[0].x, pts[0].y);
      for (let k = 1; k < 4; k += 1) g.lineTo(pts[k].x, pts[k].y);
      g.stroke();
      g.fillStyle = "#fff";
      g.strokeStyle = "#14202e";
      g.lineWidth = 1.5;
      for (let k = 0; k < 3; k += 1) {
        g.beginPath();
        g.arc(pts[k].x, pts[k].y, 4, 0, 2 * Math.PI);
        g.fill();
        g.stroke();
      }
      const bottom = it.gaugeTop + it.gaugeH;
      const y = it.gaugeTop + it.gaugeH * (1 - gaugeFraction(v.stroke_mm));
      g.fillStyle = "#1d4e89";
      g.fillRect(it.gaugeX, y, 14, bottom - y);
      if (v.mode === "POSITION") {
        const ty = it.gaugeTop + it.gaugeH * (1 - gaugeFraction(v.reference));
        g.strokeStyle = "#2f7d3b";
        g.lineWidth = 4;
        g.lineCap = "butt";
        g.beginPath();
        g.moveTo(it.gaugeX - 8, ty);
        g.lineTo(it.gaugeX + 22, ty);
        g.stroke();
        g.lineCap = "round";
      }
      g.fillStyle = "#14202e";
      g.fillText(readoutText(v), it.x0, 250);
    }
    return true;
  }

  destroy() {
    this.observer.disconnect();
  }
}
