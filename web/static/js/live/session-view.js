// Shared wiring of a live session screen: the model, the stream, the frame loop, the
// emergency stop (button always visible, Escape anywhere) and the debug handle that tests
// and the benchmark read (window.exohandLive).
import { api } from "../api.js";
import { h } from "../dom.js";
import { FrameLoop, LiveModel } from "./model.js";
import { SessionStream } from "./stream.js";

export function protocolFingers(protocol) {
  const order = ["index", "middle", "ring", "little"];
  const used = Array.isArray(protocol.fingers) ? protocol.fingers : Object.keys(protocol.fingers);
  return order.filter((f) => used.includes(f));
}

export class LiveSession {
  constructor(patientId, session) {
    this.patientId = patientId;
    this.session = session;
    this.model = new LiveModel(protocolFingers(session.protocol));
    this.views = [];
    this.loop = null;
    this.stream = new SessionStream(patientId, session.id, (msg) => this.model.feed(msg), (st) => this.onLink(st));
    this.linkStatus = h("span", { class: "muted", "aria-live": "polite" }, "connecting…");
    this.estopStatus = h("span", { role: "alert" });
    this.estopButton = h(
      "button",
      {
        type: "button",
        class: "estop",
        id: "estop",
        "aria-keyshortcuts": "Escape",
        title: "Emergency stop (Escape)",
        onclick: () => this.estop(),
      },
      "EMERGENCY STOP",
    );
    this.onKey = (ev) => {
      if (ev.key === "Escape") {
        ev.preventDefault();
        this.estop();
      }
    };
    document.addEventListener("keydown", this.onKey);
    this.model.on("estop", (r) => {
      if (r.device_acknowledged) this.estopStatus.textContent = "Emergency stop: the device has stopped.";
    });
    window.exohandLive = this;
  }

  onLink(status) {
    this.linkStatus.textContent = `stream ${status}`;
    if (this.stream.revoked) {
      this.linkStatus.className = "error";
      this.linkStatus.setAttribute("role", "alert");
    }
  }

  start(views) {
    this.views = views;
    this.loop = new FrameLoop(this.model, views);
    this.stream.open();
  }

  /** Emergency stop: over the socket and through the REST API at once (either suffices). */
  async estop() {
    this.estopButton.disabled = true;
    this.estopStatus.textContent = "Emergency stop sent…";
    this.stream.estop();
    try {
      const out = await api(`/patients/${this.patientId}/sessions/${this.session.id}/estop`, { method: "POST" });
      this.estopStatus.textContent = out.device_acknowledged
        ? "Emergency stop: the device has stopped."
        : `Emergency stop sent; the device did not confirm: ${out.error || "no answer"}.`;
    } catch (err) {
      this.estopStatus.textContent =
        err.status === 409
          ? this.estopStatus.textContent || "The session is no longer running."
          : `Emergency stop failed: ${err.message}`;
    } finally {
      this.estopButton.disabled = false;
    }
  }

  /** Inject stream messages (tests, benchmark): the same path as the WebSocket's. */
  feed(msg) {
    this.model.feed(msg);
  }

  dispose() {
    document.removeEventListener("keydown", this.onKey);
    this.stream.close();
    if (this.loop) this.loop.stop();
    for (const v of this.views) if (v.destroy) v.destroy();
    if (window.exohandLive === this) delete window.exohandLive;
  }
}
