// The live state of one session in the browser: per-finger ring buffers, events by priority,
// and signal quality (dropped frames, device-tick gaps, latency). Fed by SessionStream (or by
// `feed` in tests and benchmarks: the same code path); drawn once per animation frame.
import { Ring, percentile } from "./ring.js";

export const RATE_HZ = 20; // host telemetry rate (sec:board)
export const WINDOW_S = 30; // seconds of history on the live plots
export const CHANNELS = ["t", "stroke", "ref", "mcp", "pip", "force", "qB"];
const LATENCY_CAPACITY = 4096;
const MAX_EVENTS = 200;
const PRIORITY_RANK = { alarm: 0, warning: 1, info: 2 };

export function nowS() {
  return (performance.timeOrigin + performance.now()) / 1000;
}

export class LiveModel {
  constructor(fingers = ["index", "middle", "ring", "little"]) {
    this.fingers = fingers;
    this.rings = Object.fromEntries(fingers.map((f) => [f, new Ring(CHANNELS, WINDOW_S * RATE_HZ + 40)]));
    this.latest = {};
    this.session = null;
    this.state = null;
    this.phase = null;
    this.repetitions = 0;
    this.t_s = 0;
    this.events = [];
    this.samples = 0;
    this.droppedByServer = 0;
    this.lostTicks = 0;
    this.minTickStep = Infinity;
    this.lastTick = null;
    this.arrival = new Float64Array(LATENCY_CAPACITY);
    this.arrivalN = 0;
    this.draw = new Float64Array(LATENCY_CAPACITY);
    this.drawN = 0;
    this.drawTotal = 0;
    this.scratch = new Float64Array(LATENCY_CAPACITY);
    this.undrawn = new Float64Array(1024); // wall_s of samples received since the last draw
    this.undrawnN = 0;
    this.dirty = false;
    this.onDirty = () => {};
    this.listeners = { event: [], state: [], estop: [] };
  }

  on(kind, fn) {
    this.listeners[kind].push(fn);
  }

  emit(kind, arg) {
    for (const fn of this.listeners[kind]) fn(arg);
  }

  /** Handle one stream message (already parsed). */
  feed(msg) {
    switch (msg.type) {
      case "hello":
        this.session = msg.session;
        this.setState(msg.session.state);
        for (const text of msg.events) this.addEvent(typeof text === "string" ? JSON.parse(text) : text);
        break;
      case "telemetry":
        this.telemetry(msg);
        break;
      case "alarm": // a fault at detection, before it is stored (then an event, same alarm_id)
        this.addEvent({ ...msg, live: true });
        break;
      case "event":
        this.addEvent(msg);
        if (msg.state) this.setState(msg.state);
        break;
      case "dropped":
        this.droppedByServer = msg.total;
        break;
      case "estop_result":
        this.emit("estop", msg);
        break;
      default:
        break;
    }
  }

  setState(state) {
    if (state !== this.state) {
      this.state = state;
      this.emit("state", state);
    }
  }

  telemetry(msg) {
    const received = nowS();
    this.samples += 1;
    this.t_s = msg.t_s;
    this.phase = msg.phase;
    this.repetitions = msg.repetitions;
    if (msg.state) this.setState(msg.state);
    if (this.lastTick !== null) {
      const step = msg.tick - this.lastTick;
      if (step > 0) {
        if (step < this.minTickStep) this.minTickStep = step;
        const missed = Math.round(step / this.minTickStep) - 1;
        if (missed > 0) this.lostTicks += missed;
      }
    }
    this.lastTick = msg.tick;
    for (const [finger, v] of Object.entries(msg.fingers)) {
      const ring = this.rings[finger];
      if (!ring) continue;
      ring.push({ t: msg.t_s, stroke: v.stroke_mm, ref: v.reference, mcp: v.mcp_deg, pip: v.pip_deg, force: v.force_n, qB: v.q_B_deg });
      this.latest[finger] = v;
    }
    if (typeof msg.wall_s === "number") {
      this.arrival[this.arrivalN % LATENCY_CAPACITY] = (received - msg.wall_s) * 1000;
      this.arrivalN += 1;
      if (this.undrawnN < this.undrawn.length) this.undrawn[this.undrawnN++] = msg.wall_s;
    }
    this.dirty = true;
    this.onDirty();
  }

  /** Called after a frame has drawn every sample received since the previous one. */
  drawn(atS) {
    for (let i = 0; i < this.undrawnN; i += 1) {
      this.draw[this.drawTotal % LATENCY_CAPACITY] = (atS - this.undrawn[i]) * 1000;
      this.drawTotal += 1;
    }
    this.drawN = Math.min(this.drawTotal, LATENCY_CAPACITY);
    this.undrawnN = 0;
  }

  addEvent(ev) {
    const alarmId = ev.data && ev.data.alarm_id;
    if (!ev.live && alarmId !== undefined) {
      // the stored form of an alarm shown live: replace it in place of a second entry
      const i = this.events.findIndex((e) => e.live && e.data && e.data.alarm_id === alarmId);
      if (i >= 0) {
        this.events[i] = ev;
        this.emit("event", ev);
        return;
      }
    }
    this.events.push(ev);
    if (this.events.length > MAX_EVENTS) this.events.splice(0, this.events.length - MAX_EVENTS);
    this.emit("event", ev);
  }

  /** Events, most urgent first, newest first within a priority. */
  eventsByPriority() {
    return [...this.events].sort(
      (a, b) => PRIORITY_RANK[a.priority] - PRIORITY_RANK[b.priority] || (b.id ?? 0) - (a.id ?? 0),
    );
  }

  quality() {
    const n = Math.min(this.arrivalN, LATENCY_CAPACITY);
    return {
      samples: this.samples,
      droppedByServer: this.droppedByServer,
      lostTicks: this.lostTicks,
      arrivalP50: percentile(this.arrival, n, 50, this.scratch),
      drawP50: percentile(this.draw, this.drawN, 50, this.scratch),
      drawP99: percentile(this.draw, this.drawN, 99, this.scratch),
    };
  }

  /** Draw latencies (ms) recorded so far, oldest first within the kept window. */
  drawLatencies() {
    const n = this.drawN;
    const out = new Array(n);
    const start = this.drawTotal > LATENCY_CAPACITY ? this.drawTotal % LATENCY_CAPACITY : 0;
    for (let i = 0; i < n; i += 1) out[i] = this.draw[(start + i) % LATENCY_CAPACITY];
    return out;
  }
}

// Graceful degradation when the machine is short of CPU (many viewers on one computer): the
// lag of a frame = the newest sample's transport lag (driver -> message handled in the page,
// which grows when the service or this page's main thread wait for a core) plus the frame's
// own drawing time (not the time a sample waits for a coalesced frame, which would keep it
// coalescing). Its EWMA (about 10 frames) above LAG_HIGH_MS makes the loop redraw at most
// every COALESCE_MS, drawing all samples that arrived in between at once (none is dropped or
// skipped; their latency counts the wait); below LAG_LOW_MS it redraws with every sample again.
export const LAG_HIGH_MS = 50;
export const LAG_LOW_MS = 20;
export const COALESCE_MS = 100;
const LAG_EWMA = 0.1;

/**
 * Draws `views` (each with draw()) in the next animation frame after new samples arrive, and
 * only then: no frame is requested while nothing changed; all samples that arrived since the
 * last frame are drawn together. A view's draw() may return `true` (it drew the samples, e.g.
 * a plot) or `false` (it skipped: off screen or nothing new); a view with an `onShow` property
 * gets a callback that redraws it when it comes back on screen. Every sample's latency is
 * taken after the first frame in which a view drew it (or, if no view reports, after the
 * frame), once that drawing has run: uPlot commits in a microtask queued by setData, before
 * ours.
 */
export class FrameLoop {
  constructor(model, views) {
    this.model = model;
    this.views = views;
    this.frames = 0;
    this.drawMs = 0; // total main-thread time spent drawing, ms
    this.running = true;
    this.pending = false;
    this.forced = false;
    this.lagMs = 0; // EWMA of the frames' lag, ms (see LAG_HIGH_MS)
    this.minIntervalMs = 0; // COALESCE_MS while the machine is short of CPU
    this.coalescedFrames = 0; // frames drawn while coalescing
    this.lastDrawAt = -Infinity;
    this.timer = null;
    this.frame = () => {
      this.pending = false;
      if (!this.running || !(this.model.dirty || this.forced)) return;
      const t0 = performance.now();
      const wait = this.lastDrawAt + this.minIntervalMs - t0;
      if (wait > 4) {
        // coalescing: come back when the interval is over (a timer, not idle frames)
        if (this.timer === null) this.timer = setTimeout(() => {
          this.timer = null;
          this.request();
        }, wait);
        return;
      }
      this.lastDrawAt = t0;
      if (this.minIntervalMs) this.coalescedFrames += 1;
      const m = this.model;
      const transportMs = m.arrivalN ? m.arrival[(m.arrivalN - 1) % LATENCY_CAPACITY] : null;
      this.model.dirty = false;
      this.forced = false;
      let drew = false;
      let reported = false;
      for (const v of this.views) {
        const r = v.draw();
        if (r === true) drew = true;
        if (r === true || r === false) reported = true;
      }
      this.frames += 1;
      queueMicrotask(() => {
        if (drew || !reported) {
          this.model.drawn(nowS());
          if (transportMs !== null) this.adapt(transportMs + performance.now() - t0);
        }
        this.drawMs += performance.now() - t0;
      });
    };
    for (const v of views) if ("onShow" in v) v.onShow = () => this.invalidate();
    model.onDirty = () => this.request();
    this.request();
  }

  /** Update the lag estimate with one drawn frame's lag (ms, see LAG_HIGH_MS). */
  adapt(lagMs) {
    this.lagMs += LAG_EWMA * (lagMs - this.lagMs);
    if (this.lagMs > LAG_HIGH_MS) this.minIntervalMs = COALESCE_MS;
    else if (this.lagMs < LAG_LOW_MS) this.minIntervalMs = 0;
  }

  request() {
    if (this.running && !this.pending && this.timer === null) {
      this.pending = true;
      requestAnimationFrame(this.frame);
    }
  }

  /** Draw in the next frame even without new samples (a view came back on screen). */
  invalidate() {
    this.forced = true;
    this.request();
  }

  stop() {
    this.running = false;
    clearTimeout(this.timer);
    this.model.onDirty = () => {};
  }
}
