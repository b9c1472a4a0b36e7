// The patient's live screen: one big target (each finger's opening with the line to reach),
// the repetition count with encouragement, pause / continue / finish now (the patient
// controls their own exercise) and the emergency stop; a plain summary at the end.
import { api, apiAll } from "../api.js";
import { go } from "../app.js";
import { clear, h } from "../dom.js";
import { HandView } from "../live/hand.js";
import { LiveSession } from "../live/session-view.js";
import { isTerminal } from "../live/stream.js";
import { plainSummary } from "./home.js";

const PHASE_WORDS = {
  rest: "Rest and breathe",
  hold: "Hold still",
};

export async function render(main, [sessionId]) {
  document.body.classList.add("home");
  const [mine] = await apiAll("/patients");
  const session = await api(`/patients/${mine.id}/sessions/${sessionId}`);
  const live = new LiveSession(mine.id, session);
  const model = live.model;
  const phase = h("p", { class: "summary-big", "aria-live": "polite" }, "Get ready");
  const count = h("p", { class: "cheer", "aria-live": "polite" });
  const done = h("section", {});
  const control = (action, label, doneText) =>
    h(
      "button",
      {
        type: "button",
        class: action === "stop" ? "secondary big" : "primary big",
        "data-action": action,
        onclick: async (ev) => {
          const button = ev.currentTarget;
          button.disabled = true;
          try {
            await api(`/patients/${mine.id}/sessions/${session.id}/${action}`, { method: "POST", body: {} });
            phase.textContent = doneText;
          } catch (err) {
            phase.textContent = `Could not ${label.toLowerCase()}: ${err.message}`;
          } finally {
            button.disabled = false;
          }
        },
      },
      label,
    );
  const pause = control("pause", "Pause", "Paused. Press Continue when you are ready.");
  const resume = control("resume", "Continue", "Moving: stay relaxed");
  const stop = control("stop", "Finish now", "Finishing…");
  resume.hidden = true;
  main.append(
    live.estopButton,
    h("h1", {}, "Follow the green line"),
    h("p", {}, "The blue bar shows how far each finger is moved. Relax and let it reach the green line."),
    phase,
    count,
  );
  const view = h("div", {});
  main.append(view, h("div", { class: "controls" }, pause, resume, stop, live.estopStatus), done);
  const hand = new HandView(view, model, { big: true });
  const prescribed = session.protocol.repetitions ? session.protocol.repetitions * (session.protocol.sets || 1) : null;
  let lastReps = -1;
  const words = {
    draw() {
      if (model.repetitions !== lastReps) {
        lastReps = model.repetitions;
        if (lastReps > 0) {
          const left = prescribed ? prescribed - lastReps : null;
          count.textContent = `${lastReps}${prescribed ? ` of ${prescribed}` : ""} done${left === 1 ? ": one more!" : left === 0 ? ": finished!" : ". Keep going!"}`;
        }
      }
      const p = model.phase || "";
      phase.textContent = PHASE_WORDS[Object.keys(PHASE_WORDS).find((k) => p.includes(k))] || (model.state === "running" ? "Moving: stay relaxed" : phase.textContent);
    },
  };
  model.on("state", async (state) => {
    pause.hidden = state !== "running";
    resume.hidden = state !== "paused";
    stop.hidden = state !== "running" && state !== "paused";
    if (isTerminal(state)) {
      let summary;
      try {
        summary = plainSummary(await api(`/patients/${mine.id}/sessions/${session.id}/summary`));
      } catch {
        summary = plainSummary({ state, repetitions_completed: model.repetitions, repetitions_prescribed: prescribed, time_on_task_s: model.t_s });
      }
      clear(done).append(h("h2", {}, "Your session"), summary, h("button", { type: "button", class: "primary big", onclick: () => go("/home") }, "Back to today"));
      done.querySelector("button").focus();
    }
  });
  // When the stream ends without having told the end (a lost link), ask the service.
  const onStatus = live.stream.onStatus;
  live.stream.onStatus = (status) => {
    onStatus(status);
    if (status === "ended" || status.startsWith("closed")) {
      api(`/patients/${mine.id}/sessions/${session.id}`)
        .then((now) => model.setState(now.state))
        .catch(() => {});
    }
  };
  live.start([hand, words]);
  if (isTerminal(session.state)) model.emit("state", session.state);
  return () => {
    live.dispose();
    document.body.classList.remove("home");
  };
}
