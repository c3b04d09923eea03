// The Rigs view: the rigs the server knows, their state and nearest forecast; per rig its
// history and a trend chart of each health parameter (interval band, limit, forecast).
//
// Reads GET /api/rigs, /api/rigs/{id}/history and /api/rigs/{id}/health (docs/protocol.md).

import { api, errorText, $ } from "./util.js";

const HISTORY_ROWS = 50;

/** The earliest forecast of a rig's health object: {parameter, forecast} or null. */
export function nearestForecast(health) {
  let best = null;
  for (const [parameter, report] of Object.entries(health || {})) {
    const f = report && report.forecast;
    if (f && (!best || f.reaches_limit_at < best.forecast.reaches_limit_at)) best = { parameter, forecast: f };
  }
  return best;
}

const day = (iso) => (iso ? String(iso).slice(0, 10) : "–");
const when = (iso) => (iso ? String(iso).replace("T", " ").replace(/:\d\d(\.\d+)?(Z|\+00:00)$/, " UTC") : "–");

function cell(row, text, cls) {
  const td = document.createElement("td");
  td.textContent = text;
  if (cls) td.className = cls;
  row.appendChild(td);
  return td;
}

function forecastText(nearest) {
  if (!nearest) return "no forecast";
  const [earliest, latest] = nearest.forecast.interval;
  return `${nearest.parameter} reaches its limit around ${day(nearest.forecast.reaches_limit_at)} ` +
         `(between ${day(earliest)} and ${day(latest)})`;
}

function historyText(item) {
  if (item.kind === "episode") {
    const d = item.diagnosis || {};
    return `fault on ${item.channel || "?"}: ${d.summary || d.fault || "not diagnosed"}`;
  }
  if (item.kind === "event") return `${item.type}${item.event && item.event.summary ? `: ${item.event.summary}` : ""}`;
  if (item.kind === "analysis") {
    const n = ((item.summary || {}).detections || []).length;
    return `analysis of ${item.source}: ${n ? `${n} detection${n > 1 ? "s" : ""}` : "no fault"}`;
  }
  return `commissioned on ${item.source} (${item.preset})`;
}

export class RigsView {
  constructor() {
    this.visible = false;
    this.rigId = null;
    $("#rigs-refresh").addEventListener("click", () => this.refresh());
  }

  show(on) {
    this.visible = on;
    if (on) this.refresh();
  }

  message(text) { $("#rigs-msg").textContent = text || ""; }

  async refresh() {
    try {
      const rigs = await api("GET", "/api/rigs");
      const healths = await Promise.all(rigs.map((r) => api("GET", `/api/rigs/${encodeURIComponent(r.id)}/health`)
        .catch(() => ({}))));
      this._list(rigs, healths);
      this.message(rigs.length ? "" : "No rigs yet: commission one (hydrofdi commission RIG healthy.mcap).");
      if (this.rigId && rigs.some((r) => r.id === this.rigId)) await this.select(this.rigId);
    } catch (err) {
      this.message(`Cannot load the rigs: ${errorText(err)}`);
    }
  }

  _list(rigs, healths) {
    const body = $("#rigs-table tbody");
    body.replaceChildren();
    rigs.forEach((rig, i) => {
      const row = document.createElement("tr");
      row.dataset.rig = rig.id;
      const open = document.createElement("button");
      open.type = "button";
      open.className = "link";
      open.textContent = rig.id;
      open.addEventListener("click", () => this.select(rig.id));
      row.appendChild(document.createElement("td")).appendChild(open);
      cell(row, rig.preset || "–");
      cell(row, rig.state || "–", `state ${rig.state || ""}`);
      cell(row, day(rig.commissioned_at));
      cell(row, when(rig.last_seen));
      cell(row, forecastText(nearestForecast(healths[i])), "forecast");
      body.appendChild(row);
    });
  }

  async select(rigId) {
    this.rigId = rigId;
    const id = encodeURIComponent(rigId);
    try {
      const [history, health] = await Promise.all([
        api("GET", `/api/rigs/${id}/history?per_page=${HISTORY_ROWS}`), api("GET", `/api/rigs/${id}/health`)]);
      $("#rig-detail").hidden = false;
      $("#rig-title").textContent = `Rig ${rigId}`;
      this._history(history.items || []);
      this._charts(health);
    } catch (err) {
      this.message(`Cannot load rig ${rigId}: ${errorText(err)}`);
    }
  }

  _history(items) {
    const body = $("#rig-history tbody");
    body.replaceChildren();
    for (const item of items) {
      const row = document.createElement("tr");
      cell(row, when(item.at));
      cell(row, item.kind);
      cell(row, historyText(item));
      body.appendChild(row);
    }
  }

  _charts(health) {
    const box = $("#rig-charts");
    box.replaceChildren();
    // Parameters with a forecast first, then those with a trend, then the rest.
    const rank = ([, r]) => (r.forecast ? 0 : r.trend && r.trend.state !== "no trend" ? 1 : 2);
    const entries = Object.entries(health).filter(([, r]) => r.points && r.points.length).sort((a, b) => rank(a) - rank(b));
    for (const [parameter, report] of entries) {
      const figure = document.createElement("figure");
      figure.className = "rig-chart";
      figure.dataset.parameter = parameter;
      const caption = document.createElement("figcaption");
      const f = report.forecast;
      caption.textContent = `${parameter} (${report.unit}): ${f ? f.summary : (report.trend && report.trend.summary) || "no trend"}`;
      const plot = document.createElement("div");
      plot.className = "plot";
      figure.append(caption, plot);
      box.appendChild(figure);
      if (window.Plotly) window.Plotly.newPlot(plot, this._traces(report), this._layout(report), { displaylogo: false, responsive: true });
    }
  }

  _traces(report) {
    const t = report.points.map((p) => p.t);
    const low = report.points.map((p) => p.interval[0]), high = report.points.map((p) => p.interval[1]);
    const traces = [
      { x: t, y: high, mode: "lines", line: { width: 0 }, hoverinfo: "skip", showlegend: false },
      { x: t, y: low, mode: "lines", line: { width: 0 }, fill: "tonexty", fillcolor: "rgba(31,119,180,0.2)", name: "95 % interval" },
      { x: t, y: report.points.map((p) => p.estimate), mode: "markers", marker: { size: 4, color: "#1f77b4" }, name: "estimate" },
    ];
    const f = report.forecast;
    // A gain's or a bias's limit holds on both sides: the forecast says which one it reaches.
    const limit = f && f.limit !== undefined ? f.limit : report.limit;
    if (limit !== null && limit !== undefined) {
      const x = [t[0], t[t.length - 1], ...(f ? [f.interval[1]] : [])].sort();
      traces.push({ x: [x[0], x[x.length - 1]], y: [limit, limit], mode: "lines",
                    line: { color: "#d62728", dash: "dash" }, name: "limit" });
    }
    if (f) {
      traces.push({ x: [t[t.length - 1], f.reaches_limit_at], y: [report.points[report.points.length - 1].estimate, limit],
                    mode: "lines", line: { color: "#ff7f0e", dash: "dot" }, name: "trend" });
      traces.push({ x: [f.reaches_limit_at], y: [limit], mode: "markers", marker: { size: 9, color: "#ff7f0e", symbol: "diamond" },
                    error_x: { type: "data", symmetric: false,
                               array: [Date.parse(f.interval[1]) - Date.parse(f.reaches_limit_at)],
                               arrayminus: [Date.parse(f.reaches_limit_at) - Date.parse(f.interval[0])] },
                    name: "forecast" });
    }
    return traces;
  }

  _layout(report) {
    return { height: 240, margin: { l: 70, r: 10, t: 10, b: 40 }, xaxis: { type: "date" },
             yaxis: { title: { text: report.unit }, exponentformat: "e" }, legend: { orientation: "h" } };
  }
}
