// The WebSocket client of a live session: token first, then hello/telemetry/event/dropped
// messages handed to `onMessage`; reconnects with back-off while the session may be live,
// never after the server ended the viewer's access (`access_revoked`, then close 1008).
import { API, auth } from "../api.js";

export class SessionStream {
  constructor(patientId, sessionId, onMessage, onStatus = () => {}) {
    this.url = `${location.protocol === "https:" ? "wss" : "ws"}://${location.host}${API}/patients/${patientId}/sessions/${sessionId}/stream`;
    this.onMessage = onMessage;
    this.onStatus = onStatus;
    this.ws = null;
    this.closed = false;
    this.ended = false;
    this.revoked = null; // why the server ended this viewer's access, if it did
    this.retryMs = 500;
    this.timer = null;
  }

  open() {
    if (this.closed) return;
    const ws = new WebSocket(this.url);
    this.ws = ws;
    ws.onopen = () => {
      ws.send(JSON.stringify({ token: auth.token }));
      this.retryMs = 500;
      this.onStatus("connected");
    };
    ws.onmessage = (ev) => {
      const msg = JSON.parse(ev.data);
      if (msg.type === "hello" && isTerminal(msg.session.state)) this.ended = true;
      if (msg.type === "event" && isTerminal(msg.state)) this.ended = true;
      if (msg.type === "access_revoked") this.revoked = msg.detail;
      this.onMessage(msg);
    };
    ws.onclose = (ev) => {
      this.ws = null;
      if (this.closed) return;
      if (this.revoked) {
        this.onStatus(`closed: access ended: ${this.revoked}`);
        return;
      }
      if (this.ended || ev.code === 1000 || ev.code === 1008) {
        this.onStatus(ev.code === 1008 ? `closed: ${ev.reason}` : "ended");
        return;
      }
      this.onStatus("reconnecting");
      this.timer = setTimeout(() => this.open(), this.retryMs);
      this.retryMs = Math.min(5000, this.retryMs * 2);
    };
  }

  /** Ask for an emergency stop over the socket (true if it could be sent). */
  estop() {
    if (this.ws && this.ws.readyState === WebSocket.OPEN) {
      this.ws.send(JSON.stringify({ type: "estop" }));
      return true;
    }
    return false;
  }

  close() {
    this.closed = true;
    clearTimeout(this.timer);
    if (this.ws) this.ws.close(1000, "viewer left");
  }
}

export function isTerminal(state) {
  return state === "completed" || state === "aborted";
}
