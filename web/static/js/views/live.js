// Therapist's live session view: controls, e-stop, per-finger live plots, the animated
// hand, events by priority and signal quality; the outcome summary once the session ends.
import { api, apiAll } from "../api.js";
import { PROTOCOL_NAMES, stateBadge } from "../components.js";
import { clear, fmt, fmtDuration, h } from "../dom.js";
import { field, select } from "../forms.js";
import { HandCanvas } from "../live/hand.js";
import { FingerPlots } from "../live/plots.js";
import { LiveSession } from "../live/session-view.js";
import { isTerminal } from "../live/stream.js";

function lengthsFrom(measurements) {
  const out = {};
  for (const m of [...measurements].reverse()) out[m.finger] = [m.proximal_mm, m.middle_mm, m.distal_mm ?? 0.75 * m.middle_mm];
  return out;
}

export async function render(main, [patientId, sessionId]) {
  const [patient, session, devices, measurements] = await Promise.all([
    api(`/patients/${patientId}`),
    api(`/patients/${patientId}/sessions/${sessionId}`),
    apiAll("/devices"),
    apiAll(`/patients/${patientId}/finger-measurements`),
  ]);
  const live = new LiveSession(patientId, session);
  const model = live.model;
  const badge = h("span", {}, stateBadge(session.state));
  const clock = h("span", { class: "muted" });
  const reps = h("span", {});
  const errors = h("p", { role: "alert", class: "error" });
  const device = select(devices.filter((d) => d.is_active).map((d) => [d.id, `${d.serial} ${d.label || ""}`]), session.device_id ?? devices[0]?.id, { id: "live-device" });

  const control = async (action, body) => {
    errors.textContent = "";
    try {
      const s = await api(`/patients/${patientId}/sessions/${sessionId}/${action}`, { method: "POST", body });
      model.setState(s.state);
    } catch (err) {
      errors.textContent = `${action}: ${err.message}${err.errors.length ? ` (${err.errors.map((e) => e.message).join("; ")})` : ""}`;
    }
  };
  const buttons = {
    start: h("button", { type: "button", class: "primary big", onclick: () => control("start", { device_id: Number(device.value) || null }) }, "Start"),
    pause: h("button", { type: "button", class: "secondary big", onclick: () => control("pause") }, "Pause"),
    resume: h("button", { type: "button", class: "primary big", onclick: () => control("resume") }, "Resume"),
    stop: h("button", { type: "button", class: "secondary big", onclick: () => control("stop", {}) }, "Stop"),
  };
  const deviceField = field("Device", device);
  const syncControls = (state) => {
    clear(badge).append(stateBadge(state));
    buttons.start.hidden = deviceField.hidden = state !== "scheduled";
    buttons.pause.hidden = state !== "running";
    buttons.resume.hidden = state !== "paused";
    buttons.stop.hidden = !(state === "running" || state === "paused");
  };
  syncControls(session.state);

  const eventsList = h("ul", { class: "events", "aria-label": "Safety events and alarms, most urgent first" });
  const alarmLive = h("p", { class: "sr-only", "aria-live": "assertive" });
  const quality = h("dl", { class: "quality", "aria-label": "Signal quality" });
  const summaryHolder = h("section", { "aria-label": "Session summary" });
  const plotsHolder = h("div", { class: "live-grid" });
  const handHolder = h("div", {});

  main.append(
    live.estopButton,
    h("h1", {}, `Session #${session.id}: ${patient.identifier}`),
    h("p", {}, `${PROTOCOL_NAMES[session.protocol.kind]} · `, badge, " · ", clock, " · ", reps, " · ", live.linkStatus),
    h("div", { class: "controls" }, deviceField, buttons.start, buttons.pause, buttons.resume, buttons.stop, live.estopStatus),
    errors,
    h("div", { class: "split" }, h("div", {}, handHolder, plotsHolder), h("aside", {}, h("h2", {}, "Events"), eventsList, alarmLive, h("h2", {}, "Signal quality"), quality)),
    summaryHolder,
  );

  const hand = new HandCanvas(handHolder, model, { lengths: lengthsFrom(measurements) });
  const plots = model.fingers.map((f) => new FingerPlots(plotsHolder, f, model.rings[f], Math.min(560, Math.max(360, plotsHolder.clientWidth - 20))));
  let emgQuality = null;
  if (session.protocol.kind === "emg_mirrored") {
    api(`/patients/${patientId}/emg-calibrations/${session.protocol.emg_calibration_id}`)
      .then((c) => {
        emgQuality = c.quality_score;
      })
      .catch(() => {});
  }
  const prescribed = session.protocol.repetitions ? session.protocol.repetitions * (session.protocol.sets || 1) : null;
  const setText = (el, text) => {
    if (el.textContent !== text) el.textContent = text; // no layout work when unchanged
  };
  const status = {
    draw() {
      setText(clock, `t = ${fmtDuration(model.t_s)}${model.phase ? ` · ${model.phase}` : ""}`);
      setText(reps, `repetitions ${model.repetitions}${prescribed ? ` / ${prescribed}` : ""}`);
    },
  };
  let qualityShownAt = 0;
  const qualityCells = {}; // built once; each refresh only rewrites changed texts
  const qualityView = {
    draw() {
      const now = performance.now();
      if (now - qualityShownAt < 500) return;
      qualityShownAt = now;
      const q = model.quality();
      const rows = [
        ["Samples", q.samples],
        ["Dropped to this viewer", q.droppedByServer],
        ["Device frames lost", q.lostTicks],
        ["Latency to screen p50 / p99", `${fmt(q.drawP50, 0)} / ${fmt(q.drawP99, 0)} ms`],
        ["EMG channel quality", session.protocol.kind === "emg_mirrored" ? (emgQuality === null ? "–" : `calibration score ${emgQuality.toFixed(2)}`) : "not an EMG session"],
      ];
      for (const [k, v] of rows) {
        if (!qualityCells[k]) {
          qualityCells[k] = h("dd", { "data-quality": k });
          quality.append(h("dt", {}, k), qualityCells[k]);
        }
        setText(qualityCells[k], String(v));
      }
    },
  };
  const renderEvents = () => {
    clear(eventsList).append(
      ...model.eventsByPriority().slice(0, 60).map((e) =>
        h("li", { class: e.priority, "data-kind": e.kind }, h("strong", {}, `${e.priority.toUpperCase()} `), `${e.t_s !== null && e.t_s !== undefined ? `${fmt(e.t_s, 1)} s ` : ""}${e.message}`),
      ),
    );
  };
  model.on("event", (e) => {
    renderEvents();
    if (e.priority === "alarm") alarmLive.textContent = `Alarm: ${e.message}`;
  });
  model.on("state", async (state) => {
    syncControls(state);
    if (isTerminal(state)) {
      try {
        const summary = await api(`/patients/${patientId}/sessions/${sessionId}/summary`);
        model.repetitions = summary.repetitions_completed;
        status.draw();
        showSummary(summaryHolder, summary, patientId);
      } catch (err) {
        summaryHolder.textContent = `Summary not available: ${err.message}`;
      }
    }
  });
  live.start([...plots, hand, status, qualityView]);
  import("../live/emg-quality.js").then((m) => m.mountEmgQuality(live, quality)); // per-channel EMG quality (stream `emg_quality`)
  if (isTerminal(session.state)) model.emit("state", session.state);
  live.estopButton.focus();
  return () => live.dispose();
}

export function showSummary(holder, summary, patientId) {
  clear(holder).append(
    h("h2", {}, "Summary"),
    h(
      "p",
      {},
      `${summary.state}${summary.abort_reason ? ` (${summary.abort_reason})` : ""}: ${summary.repetitions_completed}`,
      summary.repetitions_prescribed ? ` of ${summary.repetitions_prescribed}` : "",
      ` repetitions, ${fmtDuration(summary.time_on_task_s)} on task, ${summary.safety_event_count} safety events.`,
    ),
    h(
      "table",
      { class: "list compact", "aria-label": "Outcome per finger" },
      h("thead", {}, h("tr", {}, ["Finger", "MCP RoM (deg)", "PIP RoM (deg)", "Mean / peak force (N)", "Tracking RMS (mm)"].map((t) => h("th", { scope: "col" }, t)))),
      h(
        "tbody",
        {},
        summary.fingers.map((o) => {
          const mcp = o.passive_mcp || o.active_mcp;
          const pip = o.passive_pip || o.active_pip;
          return h(
            "tr",
            {},
            h("th", { scope: "row" }, o.finger),
            h("td", {}, mcp ? fmt(mcp.rom_deg) : "–"),
            h("td", {}, pip ? fmt(pip.rom_deg) : "–"),
            h("td", {}, `${fmt(o.mean_force_n)} / ${fmt(o.peak_force_n)}`),
            h("td", {}, fmt(o.tracking_rms_mm, 2)),
          );
        }),
      ),
    ),
    h("p", {}, h("a", { href: `#/patients/${patientId}/progress` }, "Open progress")),
  );
}
