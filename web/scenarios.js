// Scenario runner: start any thesis scenario as a live stream.

import { api, errorText, $, fmtT } from "./util.js";

export class ScenarioView {
  constructor({ onStarted }) {
    this.onStarted = onStarted;
    this.scenarios = [];
  }

  async init() {
    try {
      this.scenarios = await api("GET", "/api/scenarios");
    } catch (err) {
      this._msg(`Cannot list scenarios: ${errorText(err)}`, true);
      return;
    }
    // In the server's order (natural: 8.2 before 8.10a); never re-sorted here.
    const tbody = $("#scn-table tbody");
    tbody.replaceChildren();
    for (const s of this.scenarios) {
      const tr = document.createElement("tr");
      const cells = [s.figure ? `Fig. ${s.figure}` : "–", s.name, s.title || "", s.preset || "",
        Number.isFinite(s.duration_s) ? `${fmtT(s.duration_s)} s` : ""];
      for (const c of cells) {
        const td = document.createElement("td");
        td.textContent = c;
        tr.append(td);
      }
      const td = document.createElement("td");
      const b = document.createElement("button");
      b.type = "button";
      b.className = "btn primary tiny";
      b.textContent = "Start live";
      b.dataset.scenario = s.name;
      b.setAttribute("aria-label", `Start scenario ${s.name} as a live stream`);
      b.addEventListener("click", () => this.start(s.name, b));
      td.append(b);
      tr.append(td);
      tbody.append(tr);
    }
  }

  _msg(text, error) {
    const el = $("#scn-msg");
    el.textContent = text;
    el.className = `msg ${error ? "error" : "ok"}`;
  }

  async start(name, button) {
    const speed = Number($("#scn-speed").value);
    button.disabled = true;
    this._msg(`Starting ${name}…`, false);
    try {
      const stream = await api("POST", "/api/streams", { scenario: name, speed: Number.isFinite(speed) ? speed : 1 });
      this._msg(`Started ${name} as stream ${stream.id}.`, false);
      await this.onStarted(stream);
    } catch (err) {
      this._msg(errorText(err), true);
    } finally {
      button.disabled = false;
    }
  }
}
