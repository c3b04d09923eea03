// Chart set: velocity, pressures, thesis residual-sum chart, detector statistic.
// Data come from a Ring; drawing decimates (min/max per pixel column) into
// preallocated buffers. Decimation is for drawing only: it never touches the
// samples the server judged.

import { fmtInt, fmtT } from "./util.js";

const Plotly = window.Plotly;

// Modebar buttons that send the chart or its data off the machine (Plotly's
// cloud and Chart Studio), and the ones this page does not use (PNG has its own button).
const REMOVED_BUTTONS = ["sendChartToCloud", "sendDataToCloud", "editInChartStudio", "lasso2d", "select2d", "toImage"];

// The thesis chart's subtitle: what the sum is on a live stream and in a file analysis. The
// residual is read as monitor/thesis_chart.py's THESIS_RESIDUAL reads it (|v residual| in cm/s;
// docs/decisions/011-thesis-reading.md) in passes, as `hydrofdi reproduce` reads it: each pass
// starts with a lead-in (the observer's start-up), then the sum and both lines from m = 1;
// ✕ marks where the test first decides "fault" in that pass.
export const THESIS_SUB = {
  live: "Σ |measured − observed velocity| (cm/s) from the start of each pass, against L0 (eq. 7.25) and L1 (eq. 7.26), as in Figs. 8.7–8.18; ✕ = where the test first decides “fault” in the pass",
  recorded: "Σ |measured − observed velocity| (cm/s) over the whole recording, from the start of each pass, against L0 (eq. 7.25) and L1 (eq. 7.26), as in Figs. 8.7–8.18 and `hydrofdi reproduce`; ✕ = where the test first decides “fault” in the pass",
};

// Said beside the thesis chart when its test decides "fault" where the monitor says normal.
export const THESIS_ON_NOISE = "The thesis's test, as written, decides “fault” on this rig's healthy noise (its σ and θ are the thesis's simulation's); the alarm comes from the monitor, not from this chart.";

/** The pass length in words, from the vocabulary's `thesis_chart` ({lead_s, pass_s}). */
export function passText(thesisChart, measuredS) {
  if (!thesisChart) return "";
  const lead = `${thesisChart.lead_s} s lead-in (the observer's start-up, not summed)`;
  const rig = [thesisChart.pass_s, thesisChart.pass_s + thesisChart.lead_s].some((x) => Math.abs(measuredS - x) < 0.05);
  if (Number.isFinite(measuredS) && !rig) {
    return `Pass: ${measuredS.toFixed(2)} s, one loop of the scenario (its own length).`;
  }
  return `Pass: ${thesisChart.pass_s} s after a ${lead}; a new pass also starts whenever the rig starts over.`;
}

// The thesis chart's lines: told apart by colour and dash. With θ1 < θ0 (both thesis
// parameter sets, §8.2 and §8.4) L0 (a_m) is the upper line and L1 (r_m) the lower one.
export const THESIS_LINES = {
  upper: { name: "L0, eq. 7.25", color: "#a3201a", dash: "dash" },
  lower: { name: "L1, eq. 7.26", color: "#2c6e49", dash: "dot" },
};

export const COLORS = {
  measured: "#1f4e9c",
  observed: "#d9480f",
  sum: "#1b2430",
  upper: "#a3201a",
  lower: "#2c6e49",
  stat: "#5a3d99",
  threshold: "#a3201a",
  detect: "#c62828",
  clear: "#2e7d32",
};

const MPA = 1e-6;

export const CHART_SPECS = [
  {
    id: "velocity", title: "Piston velocity", sub: "measured vs observed (cf. Figs. 8.2a, 8.15a)",
    yTitle: "velocity v (m/s)",
    traces: [
      { key: "v_measured", name: "measured", color: COLORS.measured, width: 1.3 },
      { key: "v_observed", name: "observed", color: COLORS.observed, width: 1.3 },
    ],
  },
  {
    id: "p_a", title: "Chamber A pressure p_a (cap side)", sub: "measured vs observed (cf. Figs. 8.2b, 8.15b)",
    yTitle: "p_a (MPa)", pressure: true,
    traces: [
      { key: "p_a_measured", name: "measured", color: COLORS.measured, scale: MPA, width: 1.3 },
      { key: "p_a_observed", name: "observed", color: COLORS.observed, scale: MPA, width: 1.3 },
    ],
  },
  {
    id: "p_b", title: "Chamber B pressure p_b (rod side)", sub: "measured vs observed (cf. Figs. 8.2c, 8.15c)",
    yTitle: "p_b (MPa)", pressure: true,
    traces: [
      { key: "p_b_measured", name: "measured", color: COLORS.measured, scale: MPA, width: 1.3 },
      { key: "p_b_observed", name: "observed", color: COLORS.observed, scale: MPA, width: 1.3 },
    ],
  },
  {
    id: "residual_sum", title: "Cumulative residual sum and thresholds",
    sub: THESIS_SUB.live,
    yTitle: "Σ |residual| (cm/s)", annotate: true, fitY: true, decisions: true,
    traces: [
      // Each pass is its own ramp: the lines break where a pass starts.
      { key: "residual_sum", name: "cumulative residual sum", color: COLORS.sum, width: 1.6, breakOnRestart: true },
      { key: "line_upper", ...THESIS_LINES.upper, width: 2, breakOnRestart: true },
      { key: "line_lower", ...THESIS_LINES.lower, width: 2, breakOnRestart: true },
    ],
  },
  {
    id: "statistic", title: "Active detector: statistic vs threshold", sub: "",
    yTitle: "statistic (–)", annotate: true,
    traces: [
      { key: "statistic", name: "statistic", color: COLORS.stat, width: 1.4 },
      { key: "threshold", name: "threshold", color: COLORS.threshold, width: 1.4, shape: "hv" },
    ],
  },
];

/**
 * Min/max-per-pixel-column decimation of ring column `key` over logical
 * indices [i0, i1]. Writes into outX/outY and returns the point count.
 * A NaN sample breaks the line (one NaN point per column at most). With
 * `breakOnRestart`, the line also breaks before each sample the server
 * marked `thesis_restart` (the live thesis test began a new run), so each
 * run shows as its own ramp; without that key there are no such breaks.
 */
export function decimate(ring, key, i0, i1, xa, xb, columns, scale, outX, outY, breakOnRestart = false) {
  const T = ring.cols.t, Y = ring.cols[key], cap = ring.capacity, h = ring.head;
  const R = breakOnRestart && ring.present.thesis_restart ? ring.cols.thesis_restart : null;
  const limit = outX.length - 3;
  let n = 0;
  if (i1 < i0) return 0;
  if (i1 - i0 + 1 <= 2 * columns) {
    // Few enough samples to draw each one.
    for (let i = i0; i <= i1 && n < limit; i++) {
      const p = (h + i) % cap;
      if (R && i > i0 && R[p] === 1) { outX[n] = T[p]; outY[n] = NaN; n++; }
      outX[n] = T[p]; outY[n] = Y[p] * scale; n++;
    }
    return n;
  }
  const k = columns / (xb - xa);
  let col = 0, has = false, gapCol = NaN;
  let minV = 0, maxV = 0, minT = 0, maxT = 0, minI = 0, maxI = 0;
  const flush = () => {
    if (!has || n >= limit) return;
    if (minI === maxI) { outX[n] = minT; outY[n] = minV * scale; n++; }
    else if (minI < maxI) {
      outX[n] = minT; outY[n] = minV * scale; n++;
      outX[n] = maxT; outY[n] = maxV * scale; n++;
    } else {
      outX[n] = maxT; outY[n] = maxV * scale; n++;
      outX[n] = minT; outY[n] = minV * scale; n++;
    }
    has = false;
  };
  for (let i = i0; i <= i1; i++) {
    const p = (h + i) % cap;
    const t = T[p], y = Y[p];
    const c = Math.floor((t - xa) * k);
    if (R && i > i0 && R[p] === 1 && n < limit) { // a new thesis run: break before it
      flush();
      outX[n] = t; outY[n] = NaN; n++;
    }
    if (y !== y) { // NaN: gap
      flush();
      if (c !== gapCol && n < limit) { outX[n] = t; outY[n] = NaN; n++; gapCol = c; }
      continue;
    }
    if (!has || c !== col) {
      flush();
      col = c; has = true;
      minV = maxV = y; minT = maxT = t; minI = maxI = i;
    } else if (y < minV) { minV = y; minT = t; minI = i; }
    else if (y > maxV) { maxV = y; maxT = t; maxI = i; }
  }
  flush();
  return n;
}

function extent(y) {
  let lo = Infinity, hi = -Infinity;
  for (let j = 0; j < y.length; j++) { const v = y[j]; if (v < lo) lo = v; if (v > hi) hi = v; }
  return [lo, hi];
}

/**
 * The thesis chart's y-range from the drawn [sum, upper line, lower line]: it follows the sum
 * (all of it, as the thesis's figures show it) and holds both lines whole.
 */
export function thesisRange(sum, upper, lower) {
  const [ulo, uhi] = extent(upper.y), [llo, lhi] = extent(lower.y), [slo, shi] = extent(sum.y);
  const lo = Math.min(ulo, llo, slo), hi = Math.max(uhi, lhi, shi);
  if (!(hi >= lo)) return null;
  const pad = 0.06 * Math.max(hi - lo, 1e-9);
  return [lo - pad, hi + pad];
}

/** Marker label used on charts and in lists. */
export function detectionLabel(ev) {
  return `fault detected · t = ${fmtT(ev.t_s)} s · sample ${fmtInt(ev.sample)}`;
}

export class ChartSet {
  /**
   * @param container element to fill with chart cards
   * @param opts {prefix, filename, onUserRange(range|null), subtitles: {chart id: text}}
   */
  constructor(container, opts = {}) {
    this.container = container;
    this.prefix = opts.prefix || "chart";
    this.filename = opts.filename || "hydrofdi";
    this.onUserRange = opts.onUserRange || (() => {});
    this.describe = opts.describe || (() => ""); // the stream or file shown, for PNG titles
    this.charts = [];
    this.range = null; // the x range last drawn
    this.showPressure = true;
    this.pxPerColumn = opts.pxPerColumn || 2; // one min/max pair per 2 px: sharp enough, half the SVG work
    this.note = null;
    this.subtitles = opts.subtitles || {};
    this.thesisChart = opts.thesisChart || null; // the vocabulary's {lead_s, pass_s}
    this._build();
  }

  _build() {
    // Every chart is drawn on every draw, in view or not: they share one x-range, so a line
    // (a detection, a clear) stands at the same place down the page.
    this.note = document.createElement("div");
    this.note.className = "chart-note";
    this.note.hidden = true;
    this.note.textContent = "This rig records no chamber pressures (p_a, p_b): the pressure charts are hidden.";
    for (const spec of CHART_SPECS) {
      const card = document.createElement("section");
      card.className = "chart-card";
      card.dataset.chart = spec.id;
      const head = document.createElement("div");
      head.className = "chart-head";
      const title = document.createElement("h3");
      title.className = "chart-title";
      title.textContent = spec.title;
      const sub = document.createElement("span");
      sub.className = "chart-sub";
      sub.textContent = this.subtitles[spec.id] ?? spec.sub;
      const png = document.createElement("button");
      png.type = "button";
      png.className = "btn tiny";
      png.textContent = "PNG";
      png.title = `Download "${spec.title}" as PNG`;
      png.setAttribute("aria-label", `Download ${spec.title} chart as PNG`);
      head.append(title, sub, png);
      const div = document.createElement("div");
      div.className = "chart";
      div.id = `${this.prefix}-${spec.id}`;
      div.setAttribute("role", "img");
      div.setAttribute("aria-label", `${spec.title} chart`);
      const note = document.createElement("p");
      note.className = "chart-words";
      note.hidden = true;
      card.append(head, note, div);
      if (spec.id === "p_a") this.container.append(this.note);
      this.container.append(card);
      const buffers = spec.traces.map(() => [0, 1].map(() => ({ x: null, y: null })));
      const chart = { spec, card, div, buffers, flip: 0, columns: 0, sub, note, config: this._config(spec) };
      png.addEventListener("click", () => this.downloadPng(chart));
      this.charts.push(chart);
      Plotly.newPlot(div, this._emptyTraces(spec), this._layout(spec, null, [], []), chart.config);
      div.on("plotly_relayout", (ev) => this._relayout(chart, ev));
    }
  }

  _config(spec) {
    // Nothing on a chart may talk to the internet (a rig PC is often offline,
    // and no place to share data from): no cloud or Chart Studio buttons, no
    // link, no logo, and no server URL to send to even if one reappeared.
    return {
      displaylogo: false, showSendToCloud: false, showEditInChartStudio: false, showLink: false,
      plotlyServerURL: "", showTips: false, typesetMath: false,
      responsive: true, scrollZoom: false,
      modeBarButtonsToRemove: REMOVED_BUTTONS,
      toImageButtonOptions: { filename: `${this.filename}-${spec.id}` },
    };
  }

  _emptyTraces(spec) {
    return spec.traces.map((tr) => ({
      type: "scatter", mode: "lines", name: tr.name, x: [], y: [],
      line: { color: tr.color, width: tr.width || 1.3, dash: tr.dash || "solid" },
      hovertemplate: `%{y:.4g}<extra>${tr.name}</extra>`,
    }));
  }

  _layout(spec, range, shapes, annotations) {
    return {
      uirevision: "keep",
      height: 230,
      margin: { l: 70, r: 18, t: 10, b: 42 },
      font: { family: "system-ui, -apple-system, Segoe UI, Roboto, Arial, sans-serif", size: 12, color: "#1b2430" },
      paper_bgcolor: "#ffffff",
      plot_bgcolor: "#ffffff",
      showlegend: true,
      // Legend above the plot at the left: the modebar sits at the top right.
      legend: { orientation: "h", x: 0, xanchor: "left", y: 1.02, yanchor: "bottom", bgcolor: "rgba(255,255,255,0.7)", font: { size: 12 } },
      hovermode: "x unified",
      xaxis: {
        title: { text: "time t (s)", standoff: 6 },
        range: range ? [range[0], range[1]] : undefined,
        autorange: !range,
        showgrid: true, gridcolor: "#e7eaef", zeroline: false,
        linecolor: "#8b95a3", ticks: "outside", tickcolor: "#8b95a3", mirror: true,
      },
      yaxis: {
        title: { text: spec.yTitle, standoff: 6 },
        autorange: true, showgrid: true, gridcolor: "#e7eaef",
        zeroline: true, zerolinecolor: "#c3c9d1",
        linecolor: "#8b95a3", ticks: "outside", tickcolor: "#8b95a3", mirror: true,
        exponentformat: "e", automargin: true,
      },
      shapes, annotations,
    };
  }

  _relayout(chart, ev) {
    if (this._quiet) return;
    let range = null, reset = false;
    if (ev["xaxis.range[0]"] !== undefined) range = [Number(ev["xaxis.range[0]"]), Number(ev["xaxis.range[1]"])];
    else if (Array.isArray(ev["xaxis.range"])) range = ev["xaxis.range"].map(Number);
    else if (ev["xaxis.autorange"]) reset = true;
    else return;
    if (range && this.range && Math.abs(range[0] - this.range[0]) < 1e-9 && Math.abs(range[1] - this.range[1]) < 1e-9) return;
    this.onUserRange(reset ? null : range);
  }

  setPressureVisible(show) {
    if (show === this.showPressure) return;
    this.showPressure = show;
    for (const c of this.charts) if (c.spec.pressure) c.card.hidden = !show;
    this.note.hidden = show;
    if (show) for (const c of this.charts) if (c.spec.pressure) Plotly.Plots.resize(c.div);
  }

  /** The thesis chart's words: its pass length, and whether its test fires on healthy noise. */
  _thesisNote(chart, found) {
    const parts = [passText(this.thesisChart, found.passS)];
    if (found.onNoise > 0) parts.unshift(THESIS_ON_NOISE);
    const text = parts.filter(Boolean).join(" ");
    chart.note.dataset.onNoise = found.onNoise > 0 ? "1" : "0";
    if (chart.note.textContent !== text) chart.note.textContent = text;
    chart.note.hidden = !text;
  }

  setSubtitle(id, text) {
    const c = this.charts.find((x) => x.spec.id === id);
    if (c && c.sub.textContent !== text) c.sub.textContent = text;
  }

  /**
   * Draw `ring` over x range [xa, xb].
   * markers: [{type: "fault-detected"|"fault-cleared", t_s, sample, channel}]
   */
  draw(ring, xa, xb, markers = []) {
    if (!(xb > xa)) { xb = xa + 1; }
    this.range = [xa, xb];
    const n = ring.length;
    let i0 = 0, i1 = n - 1;
    if (n) {
      i0 = Math.max(0, ring.lowerBound(xa) - 1);
      i1 = Math.min(n - 1, ring.lowerBound(xb));
    }
    const bands = this._bands(ring, i0, i1, xa, xb);
    const visibleMarkers = markers.filter((m) => m.t_s >= xa && m.t_s <= xb).slice(-40);
    for (const chart of this.charts) {
      if (chart.card.hidden) continue;
      const spec = chart.spec;
      const width = chart.div.clientWidth || 800;
      const columns = Math.max(50, Math.round((width - 90) / this.pxPerColumn));
      const flip = (chart.flip ^= 1);
      const data = spec.traces.map((tr, j) => {
        let buf = chart.buffers[j][flip];
        const need = 4 * columns + 16;
        if (!buf.x || buf.x.length < need) { buf.x = new Float64Array(need); buf.y = new Float64Array(need); }
        const count = n ? decimate(ring, tr.key, i0, i1, xa, xb, columns, tr.scale || 1, buf.x, buf.y, tr.breakOnRestart) : 0;
        return {
          type: "scatter", mode: "lines", name: tr.name,
          x: buf.x.subarray(0, count), y: buf.y.subarray(0, count),
          line: { color: tr.color, width: tr.width || 1.3, dash: tr.dash || "solid", shape: tr.shape || "linear" },
          hovertemplate: `%{y:.4g}<extra>${tr.name}</extra>`,
          connectgaps: false,
        };
      });
      if (spec.decisions) {
        const found = this._decisionTrace(ring, i0, i1, xa, xb);
        data.push(found.trace);
        this._thesisNote(chart, found);
      }
      const { shapes, annotations } = this._markers(spec, visibleMarkers, bands);
      const layout = this._layout(spec, [xa, xb], shapes, annotations);
      const yRange = spec.fitY ? thesisRange(data[0], data[1], data[2]) : null;
      if (yRange) { layout.yaxis.range = yRange; layout.yaxis.autorange = false; }
      this._quiet = true;
      try {
        Plotly.react(chart.div, data, layout, chart.config);
      } finally {
        this._quiet = false;
      }
    }
  }

  /**
   * The thesis test's "fault" decisions in view: in each pass, the first sample where the sum
   * reaches the upper line. A pass starts where the server marked `thesis_restart`, or (a file's
   * thinned traces) where the lines start again after the lead-in's gap or fall back. Also
   * returns how many of them fall in a pass where the monitor saw no fault, and the passes' length.
   */
  _decisionTrace(ring, i0, i1, xa, xb) {
    const xs = [], ys = [];
    const S = ring.cols.residual_sum, U = ring.cols.line_upper, T = ring.cols.t, cap = ring.capacity, h = ring.head;
    const R = ring.present.thesis_restart ? ring.cols.thesis_restart : null;
    const D = ring.present.decision ? ring.cols.decision : null;
    let onNoise = 0;
    const starts = [];
    if (ring.length && ring.present.residual_sum && ring.present.line_upper) {
      let lastU = NaN; // without the server's marks (a file's thinned traces): the lines fall back
      const newPass = (i) => {
        const p = (h + i) % cap;
        if (R) return i === 0 || R[p] === 1;
        const u = U[p];
        if (!Number.isFinite(u)) return i === 0;
        const fell = i === 0 || u < lastU;
        lastU = u;
        return fell;
      };
      let from = R ? Math.max(i0, 0) : 0;
      while (from > 0 && !newPass(from)) from--; // back to the start of the pass in view
      let decided = false, marked = false, fault = false;
      const endPass = () => { if (marked && !fault) onNoise++; };
      for (let i = from; i <= i1; i++) {
        const p = (h + i) % cap;
        if (newPass(i)) { endPass(); decided = marked = fault = false; starts.push(T[p]); }
        if (D && D[p] === 2) fault = true; // the monitor saw a fault in this pass
        if (decided || !(S[p] >= U[p])) continue;
        decided = true;
        if (T[p] < xa || T[p] > xb) continue;
        xs.push(T[p]); ys.push(S[p]); marked = true;
      }
      endPass();
    }
    let passS = NaN;
    if (starts.length >= 3) passS = starts[starts.length - 2] - starts[starts.length - 3];
    else if (starts.length === 2) passS = starts[1] - starts[0];
    return {
      trace: {
        type: "scatter", mode: "markers", name: "thesis test: fault (first decision of the pass)",
        x: xs, y: ys,
        marker: { symbol: "x", size: 10, color: COLORS.detect, line: { width: 2, color: COLORS.detect } },
        hovertemplate: "the test decides fault · t = %{x:.3f} s<extra>thesis test</extra>",
      },
      onNoise, passS,
    };
  }

  /** Empty every chart (another stream): nothing of the previous one stays, not even its axis. */
  reset() {
    this._quiet = true;
    try {
      for (const c of this.charts) {
        Plotly.react(c.div, this._emptyTraces(c.spec), this._layout(c.spec, null, [], []), c.config);
      }
    } finally {
      this._quiet = false;
    }
  }

  /** Shaded bands for the fault (red) and calibrating (grey) states in view. */
  _bands(ring, i0, i1, xa, xb) {
    const bands = [];
    if (!ring.length || !ring.present.decision) return bands;
    const D = ring.cols.decision, T = ring.cols.t, cap = ring.capacity, h = ring.head;
    let cur = -1, start = 0;
    for (let i = i0; i <= i1; i++) {
      const p = (h + i) % cap;
      const d = D[p];
      const code = d === 2 ? 2 : d === 0 ? 0 : -1;
      if (code !== cur) {
        if (cur !== -1) bands.push({ code: cur, x0: start, x1: T[p] });
        cur = code; start = T[p];
      }
    }
    if (cur !== -1) bands.push({ code: cur, x0: start, x1: ring.at("t", i1) });
    return bands.slice(-30).map((b) => ({ ...b, x0: Math.max(b.x0, xa), x1: Math.min(b.x1, xb) }));
  }

  _markers(spec, markers, bands) {
    const [xa, xb] = this.range || [0, 1];
    const shapes = bands.map((b) => ({
      type: "rect", xref: "x", yref: "paper", x0: b.x0, x1: b.x1, y0: 0, y1: 1, layer: "below",
      line: { width: 0 }, fillcolor: b.code === 2 ? "rgba(198,40,40,0.09)" : "rgba(110,120,135,0.10)",
    }));
    const annotations = [];
    let k = 0;
    for (const m of markers) {
      const det = m.type === "fault-detected";
      shapes.push({
        type: "line", xref: "x", yref: "paper", x0: m.t_s, x1: m.t_s, y0: 0, y1: 1,
        line: { color: det ? COLORS.detect : COLORS.clear, width: det ? 2 : 1.5, dash: det ? "solid" : "dash" },
      });
      if (det && spec.annotate) {
        annotations.push({
          x: m.t_s, xref: "x", y: 1 - 0.16 * (k % 4), yref: "paper", yanchor: "top",
          ...((m.t_s - xa) / (xb - xa) > 0.7 ? { xanchor: "right", xshift: -4, align: "right" } : { xanchor: "left", xshift: 4, align: "left" }),
          showarrow: false,
          text: `<b>fault detected</b><br>t = ${fmtT(m.t_s)} s · sample ${fmtInt(m.sample)}` +
            (m.channel ? ` · ${m.channel}` : ""),
          font: { size: 11, color: COLORS.detect }, bgcolor: "rgba(255,255,255,0.85)",
          bordercolor: COLORS.detect, borderwidth: 1, borderpad: 3,
        });
        k++;
      }
    }
    return { shapes, annotations };
  }

  /** The chart as PNG, titled with what it shows, the stream (or file) and the time range. */
  async downloadPng(chart) {
    const w = Math.max(900, chart.div.clientWidth || 900);
    const [xa, xb] = this.range || [NaN, NaN];
    const what = this.describe();
    const span = Number.isFinite(xa) ? `t = ${fmtT(xa)}–${fmtT(xb)} s` : "";
    const title = [chart.spec.title, what, span].filter(Boolean).join(" · ");
    const slug = (x) => String(x).replace(/[^\w.-]+/g, "_").replace(/^_+|_+$/g, "");
    const name = [this.filename, slug(what), chart.spec.id, Number.isFinite(xa) ? `t${Math.round(xa)}-${Math.round(xb)}s` : ""]
      .filter(Boolean).join("-");
    this._quiet = true;
    try {
      await Plotly.relayout(chart.div, { title: { text: title, x: 0.01, font: { size: 14 } }, "margin.t": 60 });
      await Plotly.downloadImage(chart.div, { format: "png", width: w, height: 400, filename: name });
    } finally {
      await Plotly.relayout(chart.div, { title: { text: "" }, "margin.t": 10 });
      this._quiet = false;
    }
  }

  resize() { for (const c of this.charts) if (!c.card.hidden) Plotly.Plots.resize(c.div); }
}
