// Calibration wizard ("Calibration for finger sizes") on the service's calibration runs
// (`/patients/{id}/calibration-runs`, app/calibration/procedure.py): the device brings the
// finger to its component's locked calibration stroke and holds it; the service names the
// slider-2 pin hole for the measured length (device.design.fit.stop_for) unless the
// therapist names the stroke and pin used. While the therapist guides the finger onto the
// pin, the wizard polls the run for the live stroke and joint-B readings and their
// stability, draws the target and the current mechanism pose, and captures when stable:
// the service reads the hold window, solves and judges the proximal length, stores the
// calibration; the result shows the estimate against the manual length; Accept puts the
// limits the design fit derived in force, Retry holds again.
import { api, apiAll } from "../api.js";
import { go } from "../app.js";
import { FINGERS } from "../components.js";
import { clear, fmt, h, notify } from "../dom.js";
import { clearErrors, field, numberInput, numberOf, select, showProblem } from "../forms.js";
import { linkageSvg } from "../linkage.js";

// Stability thresholds of the evaluator (app/calibration/evaluate.py, CalibrationCriteria);
// the run judges stability itself, these are for the explanation only.
export const STABLE = { strokeSpreadMm: 0.6, qBSpreadDeg: 1.5, strokeErrorMm: 1.0 };
const POLL_MS = 250;
const HOLD_WINDOW_S = 1.0;

export async function render(main, [patientId]) {
  const [patient, measurements, devices] = await Promise.all([
    api(`/patients/${patientId}`),
    apiAll(`/patients/${patientId}/finger-measurements`),
    apiAll("/devices"),
  ]);
  const steps = h("ol", { class: "steps", "aria-label": "Calibration steps" }, ["Finger and manual lengths", "Hold the pose", "Result"].map((t, i) => h("li", { "data-step": i + 1 }, t)));
  const body = h("div", {});
  main.append(
    h("h1", {}, `Calibration: ${patient.identifier}`),
    h("p", {}, h("a", { href: `#/patients/${patientId}/calibration` }, `← ${patient.identifier}'s calibration record`)),
    steps,
    body,
  );
  const setStep = (n) => {
    for (const li of steps.children) li.setAttribute("aria-current", Number(li.dataset.step) === n ? "step" : "false");
  };
  let cleanup = () => {};
  const state = { finger: "index", measurement: null, device: devices.find((d) => d.is_active)?.id };

  const stepOne = () => {
    cleanup();
    cleanup = () => {};
    setStep(1);
    clear(body);
    const finger = select(FINGERS.map((f) => [f, f]), state.finger, { id: "cal-finger" });
    const device = select(devices.filter((d) => d.is_active).map((d) => [d.id, `${d.serial} ${d.label || ""}`]), state.device, { id: "cal-device" });
    const proximal = numberInput("", { id: "cal-proximal" });
    const middle = numberInput("", { id: "cal-middle" });
    const stroke = numberInput(state.stroke ?? "", { id: "cal-stroke" });
    const stop = numberInput(state.stop ?? "", { id: "cal-stop" });
    const fill = () => {
      const m = measurements.find((x) => x.finger === finger.value);
      proximal.value = m ? m.proximal_mm : "";
      middle.value = m ? m.middle_mm : "";
    };
    finger.addEventListener("change", () => {
      fill();
      stroke.value = stop.value = "";
    });
    fill();
    const form = h(
      "form",
      { class: "card", novalidate: true, "aria-label": "Finger and manual lengths" },
      h("p", {}, "Measure the proximal phalanx (model length: web height plus bone) and the middle phalanx by hand; the device's estimate is compared with them, and the proximal length picks the calibration pin."),
      field("Finger", finger, { field: "body.finger" }),
      h("div", { class: "grid" }, field("Proximal phalanx", proximal, { field: "body.proximal_mm", unit: "mm" }), field("Middle phalanx", middle, { field: "body.middle_mm", unit: "mm" })),
      h(
        "fieldset",
        {},
        h("legend", {}, "Stroke and pin (leave empty: the finger component's own)"),
        h("p", { class: "muted" }, "The device holds the component's locked calibration stroke and the service names the slider-2 pin hole for this proximal length. Enter values only if the hardware is set up differently."),
        h(
          "div",
          { class: "grid" },
          field("Calibration stroke", stroke, { field: "body.calibration_stroke_mm", unit: "mm", hint: "the device holds this stroke" }),
          field("Slider-2 pin", stop, { field: "body.c2_stop_mm", unit: "mm", hint: "position of the pin on the rail" }),
        ),
      ),
      field("Device", device, { field: "body.device_id" }),
      h("button", { type: "submit", class: "primary big" }, "Next: hold the pose"),
    );
    form.addEventListener("submit", async (ev) => {
      ev.preventDefault();
      clearErrors(form);
      state.finger = finger.value;
      state.device = Number(device.value);
      state.stroke = stroke.value.trim() ? numberOf(stroke) : null;
      state.stop = stop.value.trim() ? numberOf(stop) : null;
      try {
        const prev = measurements.find((x) => x.finger === finger.value);
        const p = numberOf(proximal);
        const m = numberOf(middle);
        state.measurement =
          prev && prev.proximal_mm === p && prev.middle_mm === m
            ? prev
            : await api(`/patients/${patientId}/finger-measurements`, { method: "POST", body: { finger: state.finger, proximal_mm: p, middle_mm: m } });
        if (state.measurement !== prev) measurements.unshift(state.measurement);
        await stepTwo(form);
      } catch (err) {
        showProblem(form, err);
      }
    });
    body.append(form);
    finger.focus();
  };

  // Begin the run (the device moves the finger to the stroke), then poll it while holding.
  const stepTwo = async (form = null) => {
    const finger = state.finger;
    const m = state.measurement;
    const info = h("p", { role: "status", "aria-live": "polite" }, "The device moves the finger to the calibration stroke…");
    if (form) form.append(info);
    let run;
    try {
      run = await api(`/patients/${patientId}/calibration-runs`, {
        method: "POST",
        body: { finger, device_id: state.device, measurement_id: m.id, calibration_stroke_mm: state.stroke, c2_stop_mm: state.stop },
      });
    } catch (err) {
      info.remove();
      if (form) throw err; // shown on the fields of step 1
      body.append(h("div", { class: "error-summary", role: "alert" }, h("strong", {}, "The device cannot hold the pose"), h("p", {}, err.message)));
      return;
    }
    setStep(2);
    clear(body);
    let ended = false;
    let timer = null;
    const cancelRun = async () => {
      clearInterval(timer);
      if (ended) return;
      ended = true;
      try {
        await api(`/patients/${patientId}/calibration-runs/${run.run_id}`, { method: "DELETE" });
      } catch {
        // already ended (e-stop, or the run expired)
      }
    };
    cleanup = () => {
      cancelRun();
    };
    const target = await api(`/linkage/${finger}`, {
      query: { pose: "calibration", stroke_mm: run.calibration_stroke_mm, c2_mm: run.c2_stop_mm, proximal_mm: m.proximal_mm, middle_mm: m.middle_mm },
    }).catch(() => null);
    const errors = h("div", {});
    const readouts = h("div", { class: "readouts", "aria-label": "Live sensor values" });
    const stability = h("p", { class: "stability unstable", "aria-live": "polite" }, "waiting for readings");
    const meter = h("span", { style: "width: 0%" });
    const drawing = h("div", {}, target ? linkageSvg(target, target, "Target pose") : h("p", { class: "muted" }, "No drawing of the target pose for this pin."));
    const capture = h("button", { type: "button", class: "primary big", disabled: true }, "Capture readings");
    const abandon = h("button", { type: "button", class: "secondary", onclick: () => cancelRun().then(stepOne) }, "Back");
    const estop = h("button", { type: "button", class: "estop", id: "estop", "aria-keyshortcuts": "Escape", title: "Emergency stop (Escape)", onclick: () => emergencyStop() }, "EMERGENCY STOP");
    const estopStatus = h("span", { role: "alert" });
    const emergencyStop = async () => {
      clearInterval(timer);
      try {
        const out = await api(`/devices/${run.device_id}/estop`, { method: "POST" });
        ended = true;
        capture.disabled = true;
        estopStatus.textContent = out.device_acknowledged ? "Emergency stop: the device has stopped." : `Emergency stop sent; the device did not confirm: ${out.error || "no answer"}.`;
      } catch (err) {
        estopStatus.textContent = `Emergency stop failed: ${err.message}`;
      }
    };
    const onKey = (ev) => {
      if (ev.key === "Escape") {
        ev.preventDefault();
        emergencyStop();
      }
    };
    document.addEventListener("keydown", onKey);
    cleanup = () => {
      document.removeEventListener("keydown", onKey);
      cancelRun();
    };
    const pinText = run.pin_proximal_range_mm
      ? `the pin hole at ${fmt(run.c2_stop_mm, 2)} mm (it serves proximal lengths ${fmt(run.pin_proximal_range_mm[0])}–${fmt(run.pin_proximal_range_mm[1])} mm)`
      : `the pin at ${fmt(run.c2_stop_mm, 2)} mm (${run.pin})`;
    body.append(
      estop,
      h(
        "div",
        { class: "split" },
        h(
          "section",
          { "aria-label": "Pose" },
          h("h2", {}, "Target and current pose"),
          h("p", { "data-role": "pin" }, `The device holds the ${finger} finger at a ${fmt(run.calibration_stroke_mm, 2)} mm stroke. Insert slider 2's pin in ${pinText}, guide the finger until the slider rests on it and ask the patient to hold still.`),
          target ? h("p", { class: "muted" }, `Target: MCP ${fmt(target.mcp_deg, 0)}°, PIP ${fmt(target.pip_deg, 0)}° (dashed green line).`) : null,
          drawing,
        ),
        h(
          "section",
          { "aria-label": "Readings" },
          h("h2", {}, "Live sensor values"),
          readouts,
          h("h2", {}, "Stability"),
          stability,
          h("div", { class: "meter", role: "presentation" }, meter),
          h("p", { class: "muted" }, `Stable: over the last second the stroke varies by at most ${STABLE.strokeSpreadMm} mm and joint B by ${STABLE.qBSpreadDeg}°, within ${STABLE.strokeErrorMm} mm of the commanded stroke.`),
          info,
          errors,
          h("div", { class: "controls" }, capture, abandon, estopStatus),
        ),
      ),
    );
    info.textContent = `The finger is at ${fmt(run.stroke_reached_mm, 2)} mm.`;
    let drawing_ = false;
    let polling = false;
    const poll = async () => {
      if (polling || ended) return;
      polling = true;
      try {
        const now = await api(`/patients/${patientId}/calibration-runs/${run.run_id}`);
        const r = now.readings;
        if (now.state !== "holding" || !r) {
          info.textContent = `The hold ended (${now.state}).`;
          capture.disabled = true;
          return;
        }
        clear(readouts).append(
          ...[
            ["Stroke", `${fmt(r.stroke_mm, 2)} mm`],
            ["Target stroke", `${fmt(run.calibration_stroke_mm, 2)} mm`],
            ["Joint B", `${fmt(r.q_B_deg, 1)}°`],
            ["Stroke spread", `${fmt(r.stroke_spread_mm, 2)} mm`],
            ["Joint-B spread", `${fmt(r.q_B_spread_deg, 2)}°`],
            ["Samples (1 s)", `${r.samples}`],
          ].map(([k, val]) => h("div", { class: "readout", "data-readout": k }, h("div", { class: "muted" }, k), h("div", { class: "v" }, val))),
        );
        stability.className = `stability ${r.stable ? "stable" : "unstable"}`;
        stability.textContent = r.stable ? "Stable: capture now" : `Not stable yet: ${r.unstable_because.join(", ")}`;
        const ratio = (limit, v) => (v === null ? 0 : limit / Math.max(v, 1e-6));
        const score = Math.min(1, ratio(STABLE.strokeSpreadMm, r.stroke_spread_mm), ratio(STABLE.qBSpreadDeg, r.q_B_spread_deg), ratio(STABLE.strokeErrorMm, r.stroke_error_mm));
        meter.style.width = `${Math.round(100 * (Number.isFinite(score) ? score : 0))}%`;
        capture.disabled = !r.stable;
        if (!drawing_ && r.stroke_mm !== null) {
          drawing_ = true;
          api(`/linkage/${finger}`, { query: { pose: "readings", stroke_mm: r.stroke_mm, q_B_deg: r.q_B_deg, proximal_mm: m.proximal_mm, middle_mm: m.middle_mm } })
            .then((current) => clear(drawing).append(linkageSvg(current, target || current, `Current pose: MCP ${current.mcp_deg.toFixed(0)}°, PIP ${current.pip_deg.toFixed(0)}°; target dashed`)))
            .catch(() => {}) // the readings admit no pose (moving through a singular reading): keep the last drawing
            .finally(() => {
              drawing_ = false;
            });
        }
      } catch (err) {
        info.textContent = err.status === 404 ? "The calibration run has ended." : `Reading failed: ${err.message}`;
        if (err.status === 404) {
          ended = true;
          capture.disabled = true;
        }
      } finally {
        polling = false;
      }
    };
    timer = setInterval(poll, POLL_MS);
    poll();
    capture.addEventListener("click", async () => {
      capture.disabled = true;
      clearInterval(timer);
      info.textContent = "Reading the sensors…";
      try {
        const out = await api(`/patients/${patientId}/calibration-runs/${run.run_id}/capture`, {
          method: "POST",
          body: { hold_s: HOLD_WINDOW_S, apply_limits: false },
        });
        ended = true; // the device released the finger
        document.removeEventListener("keydown", onKey);
        stepThree(out, run);
      } catch (err) {
        capture.disabled = false;
        timer = setInterval(poll, POLL_MS);
        errors.append(h("p", { role: "alert", class: "error" }, `Capture failed: ${err.message}`));
      }
    });
  };

  const stepThree = (out, run) => {
    const cal = out.calibration;
    cleanup = () => {
      // a captured run not accepted expires in the service; nothing holds the device
    };
    setStep(3);
    clear(body);
    const ok = cal.status === "accepted";
    const lim = out.design_fit?.limits;
    const rows = [
      ["Estimated proximal length", `${fmt(cal.estimated_proximal_mm)} mm`],
      ["Manual proximal length", `${fmt(cal.manual_proximal_mm)} mm`],
      ["Difference", `${fmt(cal.deviation_from_manual_mm)} mm`],
      ["Fit RMS", `${fmt(cal.fit_rms_mm, 2)} mm`],
      ["Stroke spread", `${fmt(cal.stroke_spread_mm, 2)} mm`],
      ["Joint-B spread", `${fmt(cal.q_B_spread_deg, 2)}°`],
      ["Pin", `${fmt(run.c2_stop_mm, 2)} mm (${run.pin})`],
      lim ? ["Derived limits", `stroke ${fmt(lim.stroke_min_mm)}–${fmt(lim.stroke_max_mm)} mm, MCP ≤ ${fmt(lim.mcp_max_deg, 0)}°, PIP ≤ ${fmt(lim.pip_max_deg, 0)}°`] : null,
    ].filter(Boolean);
    const result = h(
      "section",
      { class: "card", "aria-label": "Calibration result", "data-status": cal.status },
      h("h2", {}, ok ? "Calibration accepted by the checks" : "Calibration rejected"),
      !ok ? h("p", { class: "error", role: "alert", "data-role": "reason" }, cal.rejection_reason) : null,
      ok && out.design_fit && out.design_fit.available === false ? h("p", { class: "warning" }, `Limits cannot be derived: ${out.design_fit.reason}`) : null,
      h("table", { class: "list compact" }, h("tbody", {}, rows.map(([k, v]) => h("tr", {}, h("th", { scope: "row" }, k), h("td", { "data-result": k }, v))))),
    );
    const message = h("p", { role: "status", "aria-live": "polite" });
    const retry = h("button", { type: "button", class: "secondary big", onclick: () => stepTwo().catch((err) => (message.textContent = err.message)) }, "Retry");
    const back = h("button", { type: "button", class: "secondary", onclick: () => stepOne() }, "Change lengths or pin");
    const accept = h(
      "button",
      {
        type: "button",
        class: "primary big",
        hidden: !ok || !lim,
        onclick: async () => {
          try {
            await api(`/patients/${patientId}/calibration-runs/${run.run_id}/accept`, { method: "POST" });
            notify(`Calibration #${cal.id} accepted: the ${cal.finger} finger's limits are the design fit's.`);
            go(`/patients/${patientId}/calibration`);
          } catch (err) {
            message.textContent = `Could not accept: ${err.message}`;
          }
        },
      },
      "Accept",
    );
    body.append(result, h("div", { class: "controls" }, accept, retry, back), message);
    (ok && lim ? accept : retry).focus();
  };

  stepOne();
  return () => cleanup();
}
