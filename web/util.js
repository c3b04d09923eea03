// Small helpers shared by the views.

export const $ = (sel, root = document) => root.querySelector(sel);

export class ApiError extends Error {
  constructor(status, detail, body) {
    super(detail);
    this.status = status;
    this.detail = detail;
    this.body = body;
  }
}

/** The server's own wording of an error body: `detail` when JSON, else the text. */
export function detailOf(text, status) {
  if (text) {
    try {
      const j = JSON.parse(text);
      if (j && typeof j.detail === "string") return j.detail;
      if (j && j.detail !== undefined) {
        if (Array.isArray(j.detail)) {
          return j.detail.map((d) => (d && d.msg ? `${(d.loc || []).join(".")}: ${d.msg}` : JSON.stringify(d))).join("\n");
        }
        return JSON.stringify(j.detail);
      }
      if (j && typeof j.error === "string") return j.error;
    } catch { /* not JSON: the text itself */ }
    return text;
  }
  return `HTTP ${status}`;
}

// ── API token ───────────────────────────────────────────────────────────
// A server started with HYDROFDI_API_TOKEN wants it on every write and
// upload (the page's sockets are reads: they need none, and a URL is what
// logs and proxies keep, so it never goes into one). The page takes it from its own address (`/?token=...`),
// keeps it in sessionStorage (this tab only) and takes it out of the address
// bar, so it does not end up in bookmarks or screenshots. No token: nothing
// is added anywhere.
const TOKEN_KEY = "hydrofdi.token";

function readToken() {
  let token = null;
  try {
    const url = new URL(location.href);
    if (url.searchParams.has("token")) {
      token = url.searchParams.get("token");
      url.searchParams.delete("token");
      history.replaceState(history.state, "", url.pathname + url.search + url.hash);
      if (token) sessionStorage.setItem(TOKEN_KEY, token);
      else sessionStorage.removeItem(TOKEN_KEY); // `?token=` with nothing forgets it
    }
    return token || sessionStorage.getItem(TOKEN_KEY) || null;
  } catch {
    return token || null; // storage refused (private mode): this page load only
  }
}

const TOKEN = readToken();

/** The API token this page was given, or null. */
export function apiToken() { return TOKEN; }

/** Headers that carry the token (empty without one). */
export function authHeaders() { return TOKEN ? { Authorization: `Bearer ${TOKEN}` } : {}; }

/** A WebSocket URL for `path` on this server (never with the token: see above). */
export function socketUrl(path) {
  const proto = location.protocol === "https:" ? "wss:" : "ws:";
  return `${proto}//${location.host}${path}`;
}

/** The server's words for an error, plus how to give a token when it asked for one. */
export function withTokenHint(status, detail) {
  if (status !== 401 && status !== 403) return detail;
  const hint = TOKEN ? "the token this page was given was refused; open it as /?token=... with the right one"
    : "this server needs its API token: open the page as /?token=...";
  return `${detail} (${hint})`;
}

export async function api(method, path, body, timeoutMs) {
  const write = method !== "GET" && method !== "HEAD"; // reads need no token
  const init = { method, headers: write ? { ...authHeaders() } : {} };
  if (timeoutMs) init.signal = AbortSignal.timeout(timeoutMs);
  if (body !== undefined) {
    init.headers["Content-Type"] = "application/json";
    init.body = JSON.stringify(body);
  }
  let res;
  try {
    res = await fetch(path, init);
  } catch (err) {
    throw new ApiError(0, `network error: ${err.message}`, "");
  }
  const text = await res.text();
  if (!res.ok) throw new ApiError(res.status, withTokenHint(res.status, detailOf(text, res.status)), text);
  return text ? JSON.parse(text) : null;
}

export function errorText(err) {
  if (err instanceof ApiError) return err.detail;
  return err && err.message ? err.message : String(err);
}

export function setConn(kind, text) {
  const el = $("#conn");
  el.className = `conn ${kind}`;
  const t = $("#conn-text");
  if (t.textContent !== text) t.textContent = text;
}

const CHANNEL_NAMES = {
  v: "velocity (v)",
  p_a: "chamber A pressure (p_a)",
  p_b: "chamber B pressure (p_b)",
  p_s: "supply pressure (p_s)",
  xv: "position / velocity (xv)",
  x: "position (x)",
  balances: "balance equations (balances)", // the diagnosis's own alarms (monitor/diagnosis.py)
  "thesis-sprt": "the thesis's test (thesis-sprt)", // its "fault" decisions, in a thesis scenario (monitor.py)
};

export function channelName(ch) { return CHANNEL_NAMES[ch] || String(ch); }

/** A time or duration in s: always 3 decimals (ms), the stream's own resolution. */
export function fmtT(t) { return Number.isFinite(t) ? t.toFixed(3) : "–"; }

/** A count or sample index: digits grouped by a thin space ("25 102"), everywhere. */
export function fmtInt(n) {
  return Number.isFinite(n) ? Math.round(n).toLocaleString("en-US").replace(/,/g, "\u2009") : "–";
}

export function fmtNum(v, digits = 4) {
  if (v === null || v === undefined || !Number.isFinite(v)) return "–";
  const a = Math.abs(v);
  if (a !== 0 && (a >= 1e5 || a < 1e-3)) return v.toExponential(digits - 1);
  return Number(v.toPrecision(digits)).toString();
}
