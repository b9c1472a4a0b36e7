// Patient home screen: today's exercises with a big start button, the last session in plain
// words, and the way to one's own progress. Large type, one thing per card.
import { api, apiAll, auth } from "../api.js";
import { go } from "../app.js";
import { PROTOCOL_NAMES } from "../components.js";
import { fmtDuration, h } from "../dom.js";

function isToday(iso) {
  if (!iso) return true;
  const d = new Date(iso);
  const now = new Date();
  return d.toDateString() === now.toDateString();
}

export function describe(protocol) {
  const fingers = Array.isArray(protocol.fingers) ? protocol.fingers : Object.keys(protocol.fingers);
  const what = PROTOCOL_NAMES[protocol.kind];
  const reps = protocol.repetitions ? `${protocol.repetitions} repetitions × ${protocol.sets || 1} sets` : `${Math.round(protocol.duration_s / 60)} minutes`;
  return `${what}: ${reps}, ${fingers.join(", ")} finger${fingers.length > 1 ? "s" : ""}`;
}

export async function render(main) {
  document.body.classList.add("home");
  const [mine] = await apiAll("/patients");
  main.append(h("h1", {}, `Hello, ${auth.user.full_name}`));
  if (!mine) {
    main.append(h("p", {}, "Your account is not linked to a patient record yet. Please ask your therapist."));
    return () => document.body.classList.remove("home");
  }
  const [sessions, prescriptions] = await Promise.all([
    apiAll(`/patients/${mine.id}/sessions`),
    apiAll(`/patients/${mine.id}/prescriptions`),
  ]);
  const names = new Map(prescriptions.map((p) => [p.id, p.name]));
  const today = sessions.filter(
    (s) => s.state === "running" || s.state === "paused" || (s.state === "scheduled" && isToday(s.scheduled_for)),
  );
  const message = h("p", { role: "status", "aria-live": "polite", class: "summary-big" });
  main.append(h("h2", {}, "Today's exercises"));
  if (!today.length) main.append(h("p", { class: "summary-big" }, "Nothing planned for today. Enjoy your rest!"));
  for (const s of today) {
    const live = s.state !== "scheduled";
    const open = () => go(`/home/sessions/${s.id}`);
    const start = (ev) => startExercise(mine.id, s, ev.currentTarget, message, open);
    const action = live
      ? h("button", { type: "button", class: "primary big", onclick: open }, "Join")
      : s.device_id
        ? h("button", { type: "button", class: "primary big", onclick: start }, "Start")
        : h("p", { class: "muted" }, "Your therapist has not chosen the device for this exercise yet.");
    main.append(
      h(
        "article",
        { class: "card exercise", "data-session": s.id },
        h("div", {}, h("h3", {}, names.get(s.prescription_id) || `Exercise ${s.id}`), h("p", {}, describe(s.protocol))),
        action,
      ),
    );
  }
  main.append(message);
  const last = sessions.find((s) => s.state === "completed" || s.state === "aborted");
  if (last) {
    main.append(h("h2", {}, "Your last session"));
    const summary = await api(`/patients/${mine.id}/sessions/${last.id}/summary`);
    main.append(plainSummary(summary));
  }
  main.append(h("p", {}, h("a", { class: "button secondary big", href: "#/home/progress" }, "See my progress")));
  return () => document.body.classList.remove("home");
}

const BUSY_RETRY_MS = 1000;
const BUSY_TRIES = 45; // after a stop the fingers retreat to the open pose first (409 meanwhile)

/**
 * Start the patient's own scheduled session on its device and open the live screen. While
 * the device is still busy (409: a previous exercise's fingers retreating) it waits and tries
 * again; a refusal is told in plain words with the service's reasons.
 */
async function startExercise(patientId, session, button, message, open) {
  button.disabled = true;
  message.textContent = "Starting…";
  for (let attempt = 0; button.isConnected; attempt++) {
    try {
      await api(`/patients/${patientId}/sessions/${session.id}/start`, { method: "POST", body: {} });
      message.textContent = "";
      open();
      return;
    } catch (err) {
      if (err.status === 409 && attempt < BUSY_TRIES) {
        const now = await api(`/patients/${patientId}/sessions/${session.id}`);
        if (now.state === "running" || now.state === "paused") return open();
        if (now.state === "scheduled") {
          message.textContent = "The device is getting ready. One moment…";
          await new Promise((resolve) => setTimeout(resolve, BUSY_RETRY_MS));
          continue;
        }
      }
      button.disabled = false;
      message.textContent = refusal(err);
      return;
    }
  }
}

function refusal(err) {
  if (err.status === 403) return "Your therapist starts this exercise from the clinic. Once it runs, press Join.";
  const reasons = err.errors.map((e) => e.message).filter(Boolean);
  const why = reasons.length ? reasons.join("; ") : err.message;
  return `The exercise could not start: ${why}. Please tell your therapist.`;
}

/** A session summary in plain words, with encouragement. */
export function plainSummary(summary) {
  const reps = summary.repetitions_completed;
  const of = summary.repetitions_prescribed;
  const done = summary.state === "completed";
  const cheer = done
    ? of && reps >= of
      ? "Well done: you finished every repetition!"
      : "Good work today!"
    : "The session stopped early. That is fine: rest, and try again when you feel ready.";
  return h(
    "div",
    { class: "card summary-big", "data-summary": summary.session_id },
    h("p", { class: "cheer" }, cheer),
    h("p", {}, `You did ${reps}${of ? ` of ${of}` : ""} repetitions in ${fmtDuration(summary.time_on_task_s)}.`),
  );
}
