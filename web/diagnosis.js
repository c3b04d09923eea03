// The diagnosis of a fault episode (server/hydrofdi/monitor/findings.py): which
// fault, how large with its 95 % interval, the second faults found beside it
// (`others`, strongest first) and the leading candidates. Shown beside the live
// banner, in the events list and in the recorded detections.
//
//   {fault, sensor, parameter, estimate, unit, interval: [lo, hi], summary,
//    evidence, window_s, candidates: [{fault, sensor, parameter, score}, ...],
//    others: [{fault, sensor, parameter, estimate, unit, interval, summary}, ...]}
//
// Values arrive in SI; they are shown the way the summary words them: leaks
// in L/min at 1 MPa, pressures in MPa, the bulk modulus in GPa, gains as ×1.03,
// velocity and position biases in mm/s and mm.

import { fmtNum } from "./util.js";

export const TOP_CANDIDATES = 3;
const LEAK_L_MIN_PER_SI = 1e6 * 6e4; // m³/(s·Pa) -> L/min at 1 MPa
const SI_UNITS = { "m^3/(s*Pa)": "m³/(s·Pa)", "N*s/m": "N·s/m", "1": "" };

// The classes as the summaries word them (monitor/findings.py); another is shown with spaces.
const CLASS_NAMES = {
  "supply-pressure": "supply pressure", "cross-port-leak": "cross-port leak", "external-leak": "external leak",
  "bulk-modulus": "bulk modulus", friction: "friction", "velocity-sensor": "velocity sensor",
  "position-sensor": "position sensor", "pressure-sensor": "pressure sensor",
};

/** A fault class in words: "cross-port leak", "pressure sensor p_s (bias)". */
export function faultName(fault, sensor, parameter) {
  if (!fault) return "undiagnosed";
  const name = CLASS_NAMES[fault] || String(fault).replace(/-/g, " ");
  if (!sensor) return name;
  return `${name} ${sensor}${parameter ? ` (${parameter})` : ""}`;
}

/** How a parameter's SI value is shown: {scale, unit, sign, prefix} (value × scale, then unit). */
function display(parameter, unit, sensor) {
  if (parameter === "C_i" || parameter === "C_o") return { scale: LEAK_L_MIN_PER_SI, unit: "L/min at 1 MPa" };
  if (parameter === "p_s") return { scale: 1e-6, unit: "MPa" };
  if (parameter === "beta") return { scale: 1e-9, unit: "GPa" };
  if (parameter === "gain") return { scale: 1, unit: "", prefix: "×" };
  if (parameter === "bias") {
    const byUnit = { "m/s": [1e3, "mm/s"], m: [1e3, "mm"], Pa: [1e-6, "MPa"] }[unit || ""] ||
      { v: [1e3, "mm/s"], x: [1e3, "mm"] }[sensor] || [1, SI_UNITS[unit] ?? unit ?? ""];
    return { scale: byUnit[0], unit: byUnit[1], sign: true };
  }
  return { scale: 1, unit: SI_UNITS[unit] ?? unit ?? "" };
}

function shown(value, how, digits = 3) {
  if (value === null || value === undefined || !Number.isFinite(value)) return null;
  const v = value * how.scale;
  const text = fmtNum(v, digits);
  return `${how.prefix || ""}${how.sign && v > 0 ? "+" : ""}${text}`;
}

/**
 * The estimate and its interval in readable units:
 * {value: "0.59 L/min at 1 MPa", interval: "0.56 – 0.61 L/min at 1 MPa", si: "C_i = 9.78e-12 m³/(s·Pa)"}
 * (`si` for leaks only, whose reading in L/min is derived).
 * `value`/`interval` are null when the diagnosis has none (no value fits, not diagnosed).
 */
export function sized(d) {
  if (!d || !d.parameter) return { value: null, interval: null, si: null };
  const how = display(d.parameter, d.unit, d.sensor);
  const unit = how.unit ? ` ${how.unit}` : "";
  const [lo, hi] = Array.isArray(d.interval) ? d.interval : [null, null];
  // 3 significant digits, more (up to 6) when a narrow interval would read "9.13 – 9.13"
  let digits = 3;
  while (digits < 6 && shown(lo, how, digits) !== null && shown(lo, how, digits) === shown(hi, how, digits)) digits++;
  const value = shown(d.estimate, how, digits);
  const a = shown(lo, how, digits), b = shown(hi, how, digits);
  const interval = a !== null && b !== null ? `${a} – ${b}${unit}`
    : a !== null ? `≥ ${a}${unit}` : b !== null ? `≤ ${b}${unit}` : null;
  // A leak's coefficient itself beside its reading in L/min (the summary's wording).
  const leak = d.parameter === "C_i" || d.parameter === "C_o";
  const si = leak && Number.isFinite(d.estimate) ? `${d.parameter} = ${fmtNum(d.estimate, 3)} ${SI_UNITS[d.unit] ?? d.unit}` : null;
  return { value: value === null ? null : `${value}${unit}`, interval, si };
}

/** A score 0..1 as two decimals ("0.93", "<0.01"). */
export function fmtScore(s) {
  if (!Number.isFinite(s)) return "–";
  return s > 0 && s < 0.005 ? "<0.01" : s.toFixed(2);
}

/** The first `n` candidates as [{name, score}] (name in words, score formatted). */
export function topCandidates(d, n = TOP_CANDIDATES) {
  const list = d && Array.isArray(d.candidates) ? d.candidates : [];
  return list.slice(0, n).map((c) => ({ name: faultName(c.fault, c.sensor, c.parameter), score: fmtScore(c.score) }));
}

/** The second faults of a diagnosis (`others`, strongest first; [] when none or absent). */
export function otherFaults(d) {
  return d && Array.isArray(d.others) ? d.others.filter((o) => o && o.fault) : [];
}

function oneLine(d) {
  const { value, interval } = sized(d);
  const size = value ? ` · ${value}${interval ? ` (95 %: ${interval})` : ""}` : "";
  return `${faultName(d.fault, d.sensor, d.parameter)}${size}`;
}

/**
 * One line for lists: "cross-port leak · 0.59 L/min at 1 MPa (95 %: 0.56 – 0.61 L/min at 1 MPa)",
 * each second fault after a " + ".
 */
export function diagnosisLine(d) {
  if (!d) return "";
  if (!d.fault) return String(d.summary || "not diagnosed");
  return [d, ...otherFaults(d)].map(oneLine).join(" + ");
}

function el(tag, cls, text) {
  const e = document.createElement(tag);
  if (cls) e.className = cls;
  if (text !== undefined) e.textContent = text;
  return e;
}

/** Fill `box` with the diagnosis: class, summary, estimate with interval, top candidates. */
export function renderDiagnosis(box, d, { label = "diagnosis" } = {}) {
  box.replaceChildren();
  box.dataset.fault = d && d.fault ? d.fault : "";
  if (!d) return;
  const head = el("div", "diag-head");
  head.append(el("span", "diag-label", label), el("span", "diag-fault", faultName(d.fault, d.sensor, d.parameter)));
  box.append(head);
  if (d.summary) box.append(el("div", "diag-summary", String(d.summary)));
  const { value, interval, si } = sized(d);
  if (value || interval) {
    const size = el("div", "diag-size");
    if (value) size.append(el("span", "diag-estimate", value));
    if (interval) size.append(el("span", "diag-interval", `95 % interval ${interval}`));
    if (si) size.append(el("span", "diag-si muted", si));
    box.append(size);
  }
  const others = otherFaults(d);
  if (others.length) {
    const list = el("ul", "diag-others");
    list.setAttribute("aria-label", "second faults, found with the first accounted for");
    for (const o of others) list.append(el("li", "diag-other", `and ${oneLine(o)}`));
    box.append(list);
  }
  const top = topCandidates(d);
  if (top.length) {
    const list = el("ol", "diag-candidates");
    list.setAttribute("aria-label", "leading candidates with their scores");
    for (const c of top) {
      const li = el("li");
      li.append(el("span", "diag-cand", c.name), el("span", "diag-score", c.score));
      list.append(li);
    }
    box.append(list);
  }
}
