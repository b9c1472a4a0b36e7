// Per-channel EMG signal quality on the live screen: the service's `emg_quality` stream
// messages (device/emg/quality.py: RMS, clipped and mains share and flags per channel over
// the last second, twice a second) as a small table, one row per electrode, with the
// channels that need attention named in a polite live region. Hidden until a report
// arrives (sessions that are not EMG-mirrored send none).
//
// The live model ignores message types it does not know; this module sees the stream by
// wrapping the model's `feed` (the stream calls `model.feed` for every message), so the
// live view needs only one line to mount it.
import { h } from "../dom.js";

const FLAG_WORDS = {
  flat: "flat: electrode off or dead",
  saturated: "saturated: gain too high or electrode shorted",
  line_noise: "mains noise: check the electrode contact",
};

export class EmgQualityPanel {
  constructor(holder) {
    this.rows = [];
    this.body = h("tbody", {});
    this.alert = h("p", { class: "muted", "aria-live": "polite", "data-role": "emg-quality-summary" });
    this.caption = h("caption", {}, "EMG channels (last second)");
    this.section = h(
      "section",
      { class: "emg-quality", "aria-label": "EMG channel quality", hidden: true },
      h(
        "table",
        { class: "list compact" },
        this.caption,
        h("thead", {}, h("tr", {}, ["Ch", "RMS", "Clipped", "Mains", "State"].map((t) => h("th", { scope: "col" }, t)))),
        this.body,
      ),
      this.alert,
    );
    holder.after(this.section);
    this.lastSummary = "";
  }

  row(k) {
    while (this.rows.length <= k) {
      const cells = [0, 1, 2, 3, 4].map(() => h("td", {}));
      const tr = h("tr", { "data-channel": this.rows.length }, cells);
      this.body.append(tr);
      this.rows.push({ tr, cells });
    }
    return this.rows[k];
  }

  update(msg) {
    this.section.hidden = false;
    const bad = [];
    for (const c of msg.channels) {
      const { tr, cells } = this.row(c.channel);
      const state = c.flags.length ? c.flags.map((f) => FLAG_WORDS[f] || f).join("; ") : "ok";
      const texts = [
        String(c.channel),
        c.rms.toFixed(1),
        `${(100 * c.clipped_share).toFixed(0)} %`,
        c.line_share === null ? "–" : `${(100 * c.line_share).toFixed(0)} %`,
        state,
      ];
      texts.forEach((t, i) => {
        if (cells[i].textContent !== t) cells[i].textContent = t;
      });
      const cls = c.ok ? "ok" : "alarm";
      if (tr.className !== cls) tr.className = cls;
      tr.dataset.flags = c.flags.join(" ");
      if (!c.ok) bad.push(`channel ${c.channel} ${c.flags.join(", ")}`);
    }
    const summary = bad.length ? `Check the electrodes: ${bad.join("; ")}.` : `All ${msg.channels.length} EMG channels look fine.`;
    if (summary !== this.lastSummary) {
      this.lastSummary = summary;
      this.alert.textContent = summary;
    }
  }
}

/** Show the EMG quality reports of `live` (a LiveSession) after the element `after`. */
export function mountEmgQuality(live, after) {
  const panel = new EmgQualityPanel(after);
  const model = live.model;
  const feed = model.feed.bind(model);
  model.feed = (msg) => {
    if (msg && msg.type === "emg_quality") panel.update(msg);
    else feed(msg);
  };
  return panel;
}
