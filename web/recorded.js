// Recorded view: upload an MCAP file (XHR with progress), poll the analysis,
// then chart the whole recording with every detection marked.

import { Ring } from "./ring.js";
import { ChartSet, THESIS_SUB } from "./charts.js";
import { diagnosisLine, topCandidates } from "./diagnosis.js";
import { api, authHeaders, detailOf, errorText, $, channelName, fmtInt, fmtNum, fmtT, withTokenHint } from "./util.js";

const POLL_MS = 300;

function withUnit(text, unit) { return unit && text !== "–" ? `${text} ${unit}` : text; }

/** A detection's diagnosis (`detections[].diagnosis`, the whole episode's) as a table cell. */
function diagnosisCell(d) {
  const td = document.createElement("td");
  td.className = "det-diag";
  if (!d || typeof d !== "object") { td.textContent = "–"; return td; } // an analysis without one
  const line = document.createElement("div");
  line.className = "diag-line";
  line.textContent = diagnosisLine(d);
  td.append(line);
  if (d.fault && d.summary) {
    const summary = document.createElement("div");
    summary.className = "muted";
    summary.textContent = String(d.summary);
    td.append(summary);
  }
  const top = topCandidates(d);
  if (top.length) {
    const cands = document.createElement("div");
    cands.className = "muted diag-cands";
    cands.textContent = `candidates: ${top.map((c) => `${c.name} ${c.score}`).join(" · ")}`;
    td.append(cands);
  }
  return td;
}

/**
 * A server warning for the page's reader: what it means and what to do on this page, in words;
 * the statistician's wording (the server's own text) a click away.
 */
export function readerWarning(w) {
  const text = String(w);
  const ljung = /^([\w.]+): calibration block means are not white/.exec(text) ||
    (/Ljung-Box/.test(text) ? [null, null] : null);
  if (ljung) {
    const what = ljung[1] ? `the ${channelName(ljung[1])} residual` : "a residual";
    return `While healthy, ${what} drifts slowly instead of scattering at random, so its alarm ` +
      "threshold is less exact than designed: the detections stand, but false alarms may come more often " +
      "than the design rate. To judge it better, upload a longer healthy recording of this rig.";
  }
  const short = /the recording is shorter than startup_s \+ calibration_s = ([\d.]+) s/.exec(text);
  if (short) {
    return `This recording is too short to learn this rig's healthy behaviour from (it needs ${short[1]} s), ` +
      "so it was judged against a simulated healthy run of the preset. On this page: upload a recording " +
      `that starts with at least ${short[1]} s of healthy running, or pick the rig's preset above before uploading.`;
  }
  return "";
}

export class RecordedView {
  constructor() {
    this.ring = null;
    this.detections = [];
    this.markers = [];
    this.range = null;
    this.full = null;
    this.pollTimer = null;
    this.xhr = null;
    this.analysisId = null;
    this.file = null; // the file being uploaded or analysed
    this.shownFile = null; // the file whose result is shown (kept when a later upload fails)
    this.charts = null; // built on first result (charts need a visible container to size)
    this.visible = false;
    this.residualUnits = {};
    // The chart columns are the vocabulary's frame keys: no result is drawn before they are known.
    this.vocabularyLoaded = new Promise((resolve) => { this._vocabularyResolve = resolve; });
    this._wire();
  }

  _wire() {
    const dz = $("#dropzone"), input = $("#file-input");
    dz.addEventListener("click", () => input.click());
    dz.addEventListener("keydown", (e) => {
      if (e.key === "Enter" || e.key === " ") { e.preventDefault(); input.click(); }
    });
    input.addEventListener("change", () => { if (input.files[0]) this.upload(input.files[0]); input.value = ""; });
    dz.addEventListener("dragover", (e) => { e.preventDefault(); dz.classList.add("over"); });
    dz.addEventListener("dragleave", () => dz.classList.remove("over"));
    dz.addEventListener("drop", (e) => {
      e.preventDefault();
      dz.classList.remove("over");
      const f = e.dataTransfer && e.dataTransfer.files[0];
      if (f) this.upload(f);
    });
    // A file dropped outside the zone must not navigate away from the page.
    window.addEventListener("dragover", (e) => e.preventDefault());
    window.addEventListener("drop", (e) => e.preventDefault());
  }

  /** Preset and detector menus and residual units from GET /api/vocabulary. */
  setVocabulary(vocabulary) {
    const presets = $("#rec-preset");
    for (const name of Object.keys(vocabulary.presets || {})) presets.append(new Option(name, name));
    const detectors = $("#rec-detector");
    for (const name of Object.keys(vocabulary.detectors || {})) detectors.append(new Option(name, name));
    this.residualUnits = vocabulary.residual_units || {};
    this.thesisChart = vocabulary.thesis_chart || null;
    this._vocabularyResolve();
  }

  show(visible) {
    this.visible = visible;
    if (visible && this.charts) requestAnimationFrame(() => { this.charts.resize(); this.draw(); });
  }

  _status(text, error = true) {
    const el = $("#rec-error");
    el.textContent = text;
    el.className = `msg ${error ? "error" : "ok"}`;
    // A failed upload or analysis leaves the previous result on the page, and says whose it is.
    const kept = $("#rec-kept");
    kept.hidden = !(error && text && this.shownFile);
    kept.textContent = kept.hidden ? "" : `The result below is still the previous one: ${this.shownFile}.`;
  }

  upload(file) {
    clearTimeout(this.pollTimer);
    if (this.xhr) this.xhr.abort();
    this.analysisId = null; // a poll still under way for the previous file is ignored
    this.file = file.name;
    $("#rec-status").hidden = false;
    $("#rec-file").textContent = `${file.name} · ${(file.size / 1048576).toFixed(2)} MiB`;
    this._progress("upload", 0);
    this._progress("analysis", 0);
    this._status("", false);
    const form = new FormData();
    form.append("file", file, file.name);
    const preset = $("#rec-preset").value, detector = $("#rec-detector").value;
    if (preset) form.append("preset", preset);
    if (detector) form.append("detector", detector);
    const xhr = new XMLHttpRequest();
    this.xhr = xhr;
    xhr.open("POST", "/api/analyses");
    for (const [name, value] of Object.entries(authHeaders())) xhr.setRequestHeader(name, value);
    xhr.upload.onprogress = (e) => { if (e.lengthComputable) this._progress("upload", e.loaded / e.total); };
    xhr.onload = () => {
      this.xhr = null;
      if (xhr.status === 202 || xhr.status === 200 || xhr.status === 201) {
        this._progress("upload", 1);
        let id;
        try { id = JSON.parse(xhr.responseText).id; } catch { /* handled below */ }
        if (id === undefined) { this._status(`Unexpected answer: ${xhr.responseText}`); return; }
        this.analysisId = id;
        this._status("Analysing…", false);
        this.poll();
      } else {
        this._status(withTokenHint(xhr.status, detailOf(xhr.responseText, xhr.status)));
      }
    };
    xhr.onerror = () => { this.xhr = null; this._status("Upload failed: network error."); };
    xhr.send(form);
  }

  _progress(which, frac) {
    const bar = $(`#${which}-progress`);
    bar.value = frac;
    $(`#${which}-pct`).textContent = `${Math.round(frac * 100)} %`;
  }

  async poll() {
    const id = this.analysisId;
    let st;
    try {
      st = await api("GET", `/api/analyses/${encodeURIComponent(id)}`);
    } catch (err) {
      this._status(errorText(err));
      return;
    }
    if (id !== this.analysisId) return;
    this._progress("analysis", Number(st.progress) || 0);
    if (st.status === "failed") { this._status(st.error || "analysis failed"); return; }
    if (st.status !== "done") { this.pollTimer = setTimeout(() => this.poll(), POLL_MS); return; }
    this._progress("analysis", 1);
    this._status("Analysis done.", false);
    try {
      const traces = await api("GET", `/api/analyses/${encodeURIComponent(id)}/traces?max_points=4000`);
      await this.vocabularyLoaded;
      if (id !== this.analysisId) return;
      this.showResult(id, st.result || {}, traces);
    } catch (err) {
      this._status(`Cannot load the chart data: ${errorText(err)}`);
    }
  }

  showResult(id, result, traces) {
    $("#rec-result").hidden = false;
    if (!this.charts) {
      this.charts = new ChartSet($("#rec-charts"), {
        prefix: "rec", filename: "hydrofdi-recording", onUserRange: (r) => { this.range = r || this.full; this.draw(); },
        subtitles: { residual_sum: THESIS_SUB.recorded }, thesisChart: this.thesisChart,
        describe: () => this.shownFile || "",
      });
    }
    const base = `/api/analyses/${encodeURIComponent(id)}`;
    // Named after the upload, as the server's Content-Disposition names them.
    const stem = (this.file || "").replace(/\.[^.]*$/, "").replace(/[^\w.-]+/g, "_").replace(/^[._]+|[._]+$/g, "") || id;
    for (const [sel, name] of [["#dl-mcap", "results.mcap"], ["#dl-csv", "results.csv"]]) {
      $(sel).href = `${base}/${name}`;
      $(sel).download = `${stem}-${name}`;
      $(sel).textContent = `${stem}-${name}`;
    }
    const detections = result.detections || traces.detections || [];
    this.detections = detections;
    this.markers = [
      ...detections.map((d) => ({ type: "fault-detected", ...d })),
      ...(result.cleared || []).map((c) => ({ type: "fault-cleared", ...c })),
    ].sort((a, b) => a.t_s - b.t_s);
    this._summary(result, detections);
    const n = (traces.t || []).length;
    this.ring = new Ring(Math.max(16, n));
    this.ring.push(traces);
    this.charts.setPressureVisible(Boolean(this.ring.present.p_a_measured || this.ring.present.p_b_measured));
    const t0 = this.ring.firstT(), t1 = this.ring.lastT();
    this.full = Number.isFinite(t0) ? [t0, t1 > t0 ? t1 : t0 + 1] : [0, 1];
    this.range = this.full;
    const det = result.detector && result.detector.name;
    if (det) this.charts.setSubtitle("statistic", `detector: ${det}`);
    this.shownFile = this.file;
    $("#rec-shown").textContent = this.shownFile ? `Result for ${this.shownFile}` : "";
    requestAnimationFrame(() => { this.charts.resize(); this.draw(); });
  }

  draw() {
    if (!this.ring || !this.charts || !this.range) return;
    this.charts.draw(this.ring, this.range[0], this.range[1], this.markers, true);
  }

  _summary(result, detections) {
    const box = $("#rec-summary");
    box.replaceChildren();
    const fact = (label, value, cls) => {
      const d = document.createElement("div");
      const a = document.createElement("span"); a.textContent = label;
      const b = document.createElement("span"); b.textContent = value;
      if (cls) b.className = cls;
      d.append(a, b);
      box.append(d);
    };
    fact("verdict", detections.length ? `${detections.length} fault detection${detections.length > 1 ? "s" : ""}` : "no fault detected",
      detections.length ? "verdict-fault" : "verdict-ok");
    if (detections.length) fact("first detection", `t = ${fmtT(detections[0].t_s)} s · sample ${fmtInt(detections[0].sample)}`);
    if (result.samples !== undefined) fact("samples", fmtInt(result.samples));
    if (result.duration_s !== undefined) fact("duration", `${fmtT(Number(result.duration_s))} s`);
    if (result.sample_rate_hz !== undefined) fact("rate", `${result.sample_rate_hz} Hz`);
    if (result.preset) fact("preset", result.preset);
    if (result.detector && result.detector.name) fact("detector", result.detector.name);
    if (result.channels) fact("channels", result.channels.join(", "));
    const warn = $("#rec-warnings");
    warn.replaceChildren();
    for (const w of result.warnings || []) {
      const words = readerWarning(w);
      if (!words) {
        const p = document.createElement("p");
        p.textContent = `⚠ ${w}`;
        warn.append(p);
        continue;
      }
      const box = document.createElement("details");
      box.className = "reader-warning";
      const summary = document.createElement("summary");
      summary.textContent = `⚠ ${words}`;
      const detail = document.createElement("p");
      detail.className = "muted";
      detail.textContent = `The detail: ${w}`;
      box.append(summary, detail);
      warn.append(box);
    }
    const tbody = $("#det-table tbody");
    tbody.replaceChildren();
    if (!detections.length) {
      const tr = document.createElement("tr");
      const td = document.createElement("td");
      td.colSpan = 8; td.className = "muted"; td.textContent = "No detections.";
      tr.append(td); tbody.append(tr);
    }
    detections.forEach((d, i) => {
      const tr = document.createElement("tr");
      const cells = [String(i + 1), fmtT(d.t_s), fmtInt(d.sample), channelName(d.channel),
        // A `balances` detection carries its own residual and unit (residual_unit), a
        // thesis-sprt one the velocity residual (monitor/fault_state.py).
        withUnit(fmtNum(d.residual), d.residual_unit ?? this.residualUnits[d.channel] ?? (d.channel === "thesis-sprt" ? this.residualUnits.v : undefined)),
        fmtNum(d.statistic), fmtNum(d.threshold)];
      cells.forEach((c, j) => {
        const td = document.createElement("td");
        td.textContent = c;
        if (j !== 3) td.className = "num";
        tr.append(td);
      });
      tr.append(diagnosisCell(d.diagnosis));
      tbody.append(tr);
    });
  }
}
