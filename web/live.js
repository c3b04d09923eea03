// Live view: stream picker, WebSocket with reconnect, ring buffers, fault
// banner with the episode's diagnosis, detector settings, events, rolling
// charts redrawn ≤ ~12 times/s.

import { Ring } from "./ring.js";
import { ChartSet, detectionLabel } from "./charts.js";
import { diagnosisLine, renderDiagnosis, topCandidates } from "./diagnosis.js";
import { api, errorText, $, setConn, channelName, fmtInt, fmtNum, fmtT, socketUrl } from "./util.js";

const MAX_WINDOW_S = 60;
const MIN_DRAW_INTERVAL_MS = 80; // ≈ 12 redraws per second at most
const MAX_EVENTS = 50;
const RECONNECT_MS = [500, 1000, 2000, 4000, 5000];
// The link: a stream sends ~25 frames a second. No frame for SILENT_MS and the
// banner says DISCONNECTED (the server or the rig is gone, even when the
// socket looks open); after STALE_SOCKET_MS the socket is given up and opened
// again (a dead network path never closes by itself).
const LINK_CHECK_MS = 500;
const SILENT_MS = 3000;
const STALE_SOCKET_MS = 15000;
const RECONNECT_CHECK_MS = 4000; // a server that accepts but never answers must not hold up the retry

/** The events of a `GET .../events` answer or a hello: a list, or `{events: [...]}`. */
function eventList(x) {
  if (Array.isArray(x)) return x;
  if (x && Array.isArray(x.events)) return x.events;
  return null;
}

function eventKey(e) { return `${e.type}|${e.sample}|${e.t_s}`; }

function clock(ms) { return new Date(ms).toLocaleTimeString("en-GB", { hour12: false }); }

export class LiveView {
  constructor() {
    this.streams = [];
    this.streamId = null;
    this.stream = null;
    this.ws = null;
    this.ring = null;
    this.frozen = null; // snapshot shown while paused
    this.paused = false;
    this.viewRange = null; // user range while paused; null = rolling window
    this.windowS = 10;
    this.events = [];
    this.eventKeys = new Set();
    this.dropped = 0;
    this.state = null;
    this.dirty = false;
    this.lastDraw = 0;
    this.drawCost = 0; // smoothed ms per redraw
    this.attempt = 0;
    this.reconnectTimer = null;
    this.detectors = {};
    this.bannerKey = "";
    this.stateBanner = null; // [state, head, text] the stream's state asks for
    this.diagnosis = null; // {episode: since_t_s, d: diagnosis} of the fault under way, shown beside the banner
    this.diagnosisKey = "";
    this.linkLost = false; // the socket closed unexpectedly; reconnecting
    this.lastFrameAt = null; // performance.now() of the last frame (or of the first hello)
    this.lastSample = null; // {t_s, at: Date.now()} of the last sample received
    this.lastSamples = null; // the state's sample count, to tell a restarted stream
    this.selectGen = 0;
    this.visible = true;

    this.charts = new ChartSet($("#live-charts"), {
      prefix: "live", filename: "hydrofdi-live", onUserRange: (r) => this.onUserRange(r),
      describe: () => (this.streamId ? `stream ${this.streamId}` : ""),
    });
    this._wire();
    this._loop = this._loop.bind(this);
    requestAnimationFrame(this._loop);
    setInterval(() => this._checkLink(), LINK_CHECK_MS);
  }

  _wire() {
    $("#stream-select").addEventListener("change", (e) => this.select(e.target.value));
    $("#stream-refresh").addEventListener("click", () => this.refreshStreams());
    $("#stream-stop").addEventListener("click", () => this.stopStream());
    $("#window-select").addEventListener("change", (e) => {
      this.windowS = Number(e.target.value);
      this.dirty = true;
    });
    $("#pause-btn").addEventListener("click", () => this.setPaused(!this.paused));
    $("#detector-select").addEventListener("change", (e) => this.renderOptions(e.target.value));
    $("#detector-defaults").addEventListener("click", () => this.renderOptions($("#detector-select").value));
    $("#detector-form").addEventListener("submit", (e) => { e.preventDefault(); this.applyDetector(); });
    window.addEventListener("resize", () => { this.dirty = true; });
    document.addEventListener("keydown", (e) => {
      if (!this.visible || e.target.closest("input, select, textarea")) return;
      if (e.key === " " && e.target === document.body) { e.preventDefault(); this.setPaused(!this.paused); }
    });
  }

  /** Detector menu and defaults from GET /api/vocabulary. */
  setVocabulary(vocabulary) {
    this.detectors = vocabulary.detectors || {};
    this.charts.thesisChart = vocabulary.thesis_chart || null;
    const sel = $("#detector-select");
    sel.replaceChildren();
    for (const name of Object.keys(this.detectors)) sel.append(new Option(name, name));
    const current = this.state && this.state.detector;
    if (current && this.detectors[current]) sel.value = current;
    this.renderOptions(sel.value);
  }

  async init() {
    await this.refreshStreams();
  }

  /** Until the first sample the charts are covered by "waiting for data" (no empty axes). */
  _waiting(on) {
    const box = $("#live-charts");
    box.classList.toggle("waiting", on);
    $("#live-waiting").hidden = !on;
    if (!on) requestAnimationFrame(() => this.charts.resize());
  }

  showProblem(text) { this._setBannerText("unknown", "NO SERVER", text); }

  show(visible) {
    this.visible = visible;
    if (visible) { this.dirty = true; requestAnimationFrame(() => this.charts.resize()); }
  }

  // ── streams ────────────────────────────────────────────────────────────
  async refreshStreams(selectId) {
    try {
      this.streams = await api("GET", "/api/streams");
    } catch (err) {
      this._setBannerText("unknown", "NO SERVER", `Cannot list streams: ${errorText(err)}`);
      return;
    }
    const sel = $("#stream-select");
    sel.replaceChildren();
    if (!this.streams.length) {
      const o = new Option("no streams — start a scenario", "");
      sel.append(o);
    }
    if (this.stoppedBanner && this.streams.length && !selectId) sel.append(new Option("— pick a stream —", ""));
    for (const s of this.streams) {
      const note = s.state === "stopped" ? " — stopped" : s.error ? " — restarted after an error" : "";
      sel.append(new Option(`${s.id} — ${s.source} (${s.preset}, ${s.sample_rate_hz} Hz)${note}`, s.id));
    }
    if (this.defaultStreamId === undefined) this.defaultStreamId = this.streams[0] ? String(this.streams[0].id) : null;
    const want = selectId ?? this.streamId ?? (this.stoppedBanner ? null : this.streams[0] && this.streams[0].id);
    if (want && this.streams.some((s) => String(s.id) === String(want))) {
      sel.value = String(want);
      if (String(want) !== String(this.streamId)) this.select(want);
    } else if (!this.streams.length) {
      if (this.streamId) this.disconnect();
      this.streamId = null;
      this._renderBanner();
    }
  }

  async stopStream() {
    if (!this.streamId) return;
    const id = this.streamId;
    // The server's own stream (the first it lists, started from its configuration) is asked about once.
    if (id === this.defaultStreamId &&
        !window.confirm(`Stop stream ${id}? It is the server's default stream: it stays stopped until the server restarts.`)) return;
    try { await api("DELETE", `/api/streams/${encodeURIComponent(id)}`); } catch (err) { this._detectorMsg(errorText(err), true); return; }
    const last = this.ring && Number.isFinite(this.ring.lastT()) ? `; the charts show its samples up to t = ${fmtT(this.ring.lastT())} s` : "";
    this.disconnect();
    this.streamId = null;
    this.state = null;
    this.diagnosis = null;
    this.stoppedBanner = ["stopped", "STOPPED", `stream ${id} was stopped${last}. Pick another stream or start a scenario.`];
    setConn("", `stream ${id} stopped`);
    this._renderBanner();
    await this.refreshStreams();
  }

  async select(id) {
    if (!id) return;
    this.disconnect();
    this.streamId = String(id);
    this.stoppedBanner = null;
    this._waiting(true);
    $("#stream-select").value = this.streamId;
    this.stream = this.streams.find((s) => String(s.id) === this.streamId) || null;
    const gen = ++this.selectGen;
    this._clearEvents();
    this.dropped = 0; this._showDropped();
    this.setPaused(false);
    if (this.ring) this.ring.clear();
    this.charts.reset(); // nothing of the previous stream stays, not even an axis
    this.state = null;
    this.diagnosis = null;
    this.linkLost = false; this.lastFrameAt = null; this.lastSample = null; this.lastSamples = null;
    this.stateBanner = ["unknown", "CONNECTING", `Stream ${this.streamId}…`];
    this._renderBanner();
    try {
      const st = await api("GET", `/api/streams/${encodeURIComponent(this.streamId)}/state`);
      if (gen === this.selectGen) this.applyState(st);
    } catch (err) { /* the WebSocket hello carries the state too */ }
    if (gen === this.selectGen) this.connect();
  }

  // ── WebSocket ─────────────────────────────────────────────────────────
  connect() {
    if (!this.streamId) return;
    const ws = new WebSocket(socketUrl(`/ws/streams/${encodeURIComponent(this.streamId)}`));
    this.ws = ws;
    ws.onopen = () => {
      if (this.ws !== ws) return;
      this.attempt = 0;
      $("#reconnect-note").hidden = true;
      setConn("open", `live · stream ${this.streamId}`);
    };
    ws.onmessage = (ev) => {
      if (this.ws !== ws) return;
      let msg;
      try { msg = JSON.parse(ev.data); } catch { return; }
      this.onMessage(msg);
    };
    ws.onclose = () => {
      if (this.ws !== ws) return; // closed on purpose
      this.ws = null;
      this.linkLost = true;
      this._renderBanner();
      this._scheduleReconnect();
    };
    ws.onerror = () => { /* onclose follows */ };
  }

  disconnect() {
    clearTimeout(this.reconnectTimer);
    this.reconnectTimer = null;
    const ws = this.ws;
    this.ws = null;
    if (ws) { try { ws.close(1000); } catch { /* ignore */ } }
    this.linkLost = false;
    $("#reconnect-note").hidden = true;
    setConn("", "not connected");
  }

  _scheduleReconnect() {
    const delay = RECONNECT_MS[Math.min(this.attempt, RECONNECT_MS.length - 1)];
    this.attempt++;
    $("#reconnect-note").hidden = false;
    $("#reconnect-note").textContent = `connection lost — reconnecting (attempt ${this.attempt})…`;
    setConn("retry", "reconnecting…");
    clearTimeout(this.reconnectTimer);
    this.reconnectTimer = setTimeout(async () => {
      if (!this.streamId) return;
      // A stream that no longer exists will not come back: refresh the list instead.
      try {
        await api("GET", `/api/streams/${encodeURIComponent(this.streamId)}/state`, undefined, RECONNECT_CHECK_MS);
      } catch (err) {
        if (err.status === 404) { this.disconnect(); await this.refreshStreams(); return; }
      }
      if (!this.streamId || this.ws) return;
      this.connect();
    }, delay);
  }

  _ensureRing(rate) {
    const cap = Math.ceil((rate || 1000) * MAX_WINDOW_S * 1.05) + 256;
    if (!this.ring || this.ring.capacity !== cap) {
      this.ring = new Ring(cap);
      this.frozen = new Ring(cap);
    }
  }

  onMessage(msg) {
    switch (msg.type) {
      case "hello":
        this.stream = msg.stream || this.stream;
        this._ensureRing(this.stream && this.stream.sample_rate_hz);
        this.ring.clear();
        this.linkLost = false;
        if (this.lastFrameAt === null) this.lastFrameAt = performance.now();
        this._helloEvents(msg);
        if (msg.state) this.applyState(msg.state);
        this._streamInfo();
        break;
      case "history":
        if (!this.ring) this._ensureRing(this.stream && this.stream.sample_rate_hz);
        this.ring.clear();
        this._ingest(msg);
        break;
      case "frame":
        if (!this.ring) this._ensureRing(this.stream && this.stream.sample_rate_hz);
        this.lastFrameAt = performance.now();
        this._ingest(msg);
        if (msg.state) this.applyState(msg.state);
        break;
      case "event":
        if (msg.event) this.addEvent(msg.event);
        break;
      case "error": // the stream's monitor or source failed: it restarted or stopped
        if (msg.state) this.applyState(msg.state);
        break;
      case "dropped":
        this.dropped += Number(msg.frames) || 0;
        this._showDropped();
        break;
      default:
        break;
    }
  }

  _ingest(frame) {
    const first = this.lastSample === null;
    if (this.ring.push(frame)) this.lastSample = { t_s: this.ring.lastT(), at: Date.now() };
    if (first && this.lastSample !== null) { // the first data: charts and the state's banner
      this._waiting(false);
      if (this.state) this.applyState(this.state);
    }
    this.charts.setPressureVisible(this.ring.present.p_a_measured || this.ring.present.p_b_measured);
    if (Array.isArray(frame.events)) for (const e of frame.events) this.addEvent(e);
    this.dirty = true;
  }

  // ── state banner ──────────────────────────────────────────────────────
  applyState(st) {
    if (!st) return;
    this.state = st;
    const s = st.state;
    let head, text;
    if (s === "fault") {
      head = "FAULT";
      const since = Number.isFinite(st.since_t_s) ? `since t = ${fmtT(st.since_t_s)} s` : "";
      // In the fault state the server's `channel` is the residual that opened this fault.
      const fired = st.channel ? `residual fired: ${channelName(st.channel)}` : "";
      text = [since, fired].filter(Boolean).join(" — ");
    } else if (s === "calibrating") {
      head = "CALIBRATING";
      text = "learning the healthy residuals; detection starts when calibration ends";
    } else if (s === "normal") {
      head = "NORMAL";
      text = Number.isFinite(st.since_t_s) ? `no fault · last fault cleared at t = ${fmtT(st.since_t_s)} s` : "no fault";
    } else if (s === "stopped") {
      head = "STOPPED";
      text = "the stream stopped; it gets no more samples";
    } else {
      head = String(s || "UNKNOWN").toUpperCase();
      text = "";
    }
    if (st.error) text = [text, `⚠ ${st.error}`].filter(Boolean).join(" — ");
    // What the stream calibrated on, when it matters (a thesis scenario's one-loop healthy twin).
    if (st.calibration_note) text = [text, `note: ${st.calibration_note}`].filter(Boolean).join(" — ");
    this.stateBanner = [s, head, text];
    // No sample drawn yet: the state's NORMAL would speak of data the page does not show.
    if (this.lastSample === null && s !== "stopped") {
      this.stateBanner = ["unknown", "WAITING", `waiting for data from stream ${this.streamId}…`];
    }
    this._stateDiagnosis(st);
    if (Number.isFinite(st.samples)) this.lastSamples = st.samples;
    this._renderBanner();
    this._fact("#fact-detector", st.detector || "–");
    this._fact("#fact-stat", `${fmtNum(st.statistic)} / ${fmtNum(st.threshold)}`);
    this._fact("#fact-t", Number.isFinite(st.last_t_s) ? `${fmtT(st.last_t_s)} s` : "–");
    this._fact("#fact-samples", fmtInt(st.samples));
    if (st.detector && this.detectors[st.detector] && $("#detector-select").dataset.synced !== st.detector &&
        document.activeElement?.closest("#detector-form") == null) {
      $("#detector-select").value = st.detector;
      $("#detector-select").dataset.synced = st.detector;
      this.renderOptions(st.detector);
    }
  }

  /**
   * The diagnosis beside the banner follows the state: in `fault` the state's own
   * (it grows with the evidence), else none. A state without one keeps what the
   * episode's fault-detected event brought.
   */
  _stateDiagnosis(st) {
    if (st.state !== "fault") this.diagnosis = null;
    else if (st.diagnosis) this.diagnosis = { episode: st.since_t_s, d: st.diagnosis };
    else if (this.diagnosis && this.diagnosis.episode !== st.since_t_s) this.diagnosis = null;
  }

  /** A fault-detected event's diagnosis (so far) opens the panel when the state has none for its episode yet. */
  _eventDiagnosis(e) {
    const st = this.state;
    if (e.type !== "fault-detected" || !e.diagnosis || typeof e.diagnosis !== "object") return;
    if (!st || st.state !== "fault" || st.since_t_s !== e.t_s) return; // an older episode's
    if (this.diagnosis && this.diagnosis.episode === e.t_s) return; // the state's is newer
    this.diagnosis = { episode: e.t_s, d: e.diagnosis };
    this._renderDiagnosis();
  }

  _renderDiagnosis(down = this._linkDown()) {
    const box = $("#diagnosis");
    const d = !down && this.streamId && this.diagnosis ? this.diagnosis.d : null; // none stale while no data flows
    const key = d ? `${d.summary}|${diagnosisLine(d)}|${topCandidates(d).map((c) => c.name + c.score).join()}` : "";
    if (key !== this.diagnosisKey) {
      this.diagnosisKey = key;
      renderDiagnosis(box, d);
    }
    box.hidden = !d;
  }

  _fact(sel, text) { const el = $(sel); if (el.textContent !== text) el.textContent = text; }

  // ── the link: DISCONNECTED when no data flows ─────────────────────────
  /** Why the page has no live data now ("lost", "silent"), or null while data flows. */
  _linkDown() {
    if (!this.streamId) return null;
    if (this.linkLost) return "lost";
    if (this.state && this.state.state === "stopped") return null; // a stopped stream sends nothing, and says so
    if (this.ws && this.ws.readyState === WebSocket.OPEN && this.lastFrameAt !== null &&
        performance.now() - this.lastFrameAt > SILENT_MS) return "silent";
    return null;
  }

  _checkLink() {
    const ws = this.ws;
    if (this.streamId && ws && !this.linkLost && this.lastFrameAt !== null &&
        performance.now() - this.lastFrameAt > STALE_SOCKET_MS) {
      // Silent this long: the path may be dead without the socket knowing. Open a new one.
      this.ws = null;
      try { ws.close(4000, "silent"); } catch { /* ignore */ }
      this.linkLost = true;
      this._scheduleReconnect();
    }
    this._renderBanner();
  }

  /** The banner: the stream's state while data flows, else DISCONNECTED with the last sample. */
  _renderBanner() {
    if (!this.streamId) { // none chosen: the one stopped here, or none at all
      this._renderDiagnosis(null);
      this._setBannerText(...(this.stoppedBanner || ["unknown", "NO STREAM", "Pick a stream or start a scenario."]));
      return;
    }
    const down = this._linkDown();
    this._renderDiagnosis(down);
    if (!down) {
      if (this.stateBanner) this._setBannerText(...this.stateBanner);
      if (this.ws && this.ws.readyState === WebSocket.OPEN) setConn("open", `live · stream ${this.streamId}`);
      return;
    }
    if (down === "silent") setConn("retry", "no data");
    const why = down === "lost" ? "connection to the server lost — reconnecting"
      : `no data from the server since ${clock(this.lastSample ? this.lastSample.at : Date.now() - SILENT_MS)}`;
    const last = this.lastSample
      ? `last sample t = ${fmtT(this.lastSample.t_s)} s, received ${clock(this.lastSample.at)}`
      : "no sample received yet";
    this._setBannerText("disconnected", "DISCONNECTED", `${why} · ${last}`);
  }

  _setBannerText(state, head, text) {
    const key = `${state}|${head}|${text}`;
    if (key === this.bannerKey) return;
    this.bannerKey = key;
    const banner = $("#banner");
    banner.className = `banner state-${["normal", "calibrating", "fault", "disconnected", "stopped"].includes(state) ? state : "unknown"}`;
    banner.dataset.state = state || "unknown";
    $("#banner-state").textContent = head;
    $("#banner-text").textContent = text;
  }

  _streamInfo() {
    const s = this.stream;
    $("#stream-info").textContent = s ? `${s.source} · ${s.preset} · ${s.sample_rate_hz} Hz` : "";
  }

  _showDropped() {
    const el = $("#dropped-note");
    el.hidden = this.dropped === 0;
    el.textContent = `${this.dropped} frame${this.dropped === 1 ? "" : "s"} dropped (client too slow)`;
  }

  // ── events ────────────────────────────────────────────────────────────
  _clearEvents() {
    this.events = [];
    this.eventKeys.clear();
    this._renderEvents();
    this.dirty = true;
  }

  /**
   * A hello starts the list afresh: the server's events of this stream (in the
   * hello, else from GET /api/streams/{id}/events) replace whatever was shown,
   * so a restarted stream does not keep the old run's events. A server with
   * neither keeps the list on a reconnect to the same run (the sample count
   * went on) and clears it when the stream began again.
   */
  _helloEvents(msg) {
    this.helloGen = (this.helloGen || 0) + 1; // a list fetched for an older hello must not win
    const given = eventList(msg.events);
    if (given) {
      this._clearEvents();
      this.addEvents(given);
      return;
    }
    const samples = msg.state && msg.state.samples;
    if (!(Number.isFinite(samples) && Number.isFinite(this.lastSamples) && samples >= this.lastSamples)) this._clearEvents();
    this._loadEvents(true);
  }

  /** Merge the stream's recent events from the server (absent on older servers: nothing happens). */
  async _loadEvents(replace = false) {
    const id = this.streamId, gen = this.selectGen, hello = this.helloGen;
    let answer;
    try {
      answer = await api("GET", `/api/streams/${encodeURIComponent(id)}/events`);
    } catch { return; } // no such endpoint, or the stream went: frames bring the new events
    const list = eventList(answer);
    if (!list || gen !== this.selectGen || id !== this.streamId || hello !== this.helloGen) return;
    if (replace) {
      // Keep what frames brought since: the server's list holds them too, or they are newer.
      const since = this.events;
      this._clearEvents();
      this.addEvents(list);
      this.addEvents(since);
    } else {
      this.addEvents(list);
    }
  }

  addEvents(list) { for (const e of list) this.addEvent(e, false); this._renderEvents(); }

  addEvent(e, render = true) {
    if (!e || !e.type) return;
    const key = eventKey(e);
    if (this.eventKeys.has(key)) return;
    this.eventKeys.add(key);
    this.events.push(e);
    if (this.events.length > 1 && this.events[this.events.length - 2].t_s > e.t_s) {
      this.events.sort((a, b) => a.t_s - b.t_s || a.sample - b.sample);
    }
    while (this.events.length > MAX_EVENTS) this.eventKeys.delete(eventKey(this.events.shift()));
    this._eventDiagnosis(e);
    if (render) this._renderEvents();
    this.dirty = true;
  }

  _renderEvents() {
    const list = $("#event-list");
    list.replaceChildren();
    if (!this.events.length) {
      const li = document.createElement("li");
      li.className = "empty";
      li.textContent = "No events yet.";
      list.append(li);
    }
    for (let i = this.events.length - 1; i >= 0; i--) {
      const e = this.events[i];
      const li = document.createElement("li");
      const tag = document.createElement("span");
      const det = e.type === "fault-detected";
      const load = e.type === "operating-change"; // no fault: the external load changed
      const lost = e.type === "samples-lost"; // the broker kept none of these samples
      tag.className = `tag ${det ? "det" : load || lost ? "op" : "clr"}`;
      tag.textContent = det ? "FAULT" : load ? "LOAD" : lost ? "LOST" : "CLEAR";
      const body = document.createElement("span");
      body.className = "ev-body";
      body.textContent = det
        ? `${detectionLabel(e).replace("fault detected · ", "")}${e.channel ? ` · ${channelName(e.channel)}` : ""}`
        : load ? `${e.summary} · t = ${fmtT(Number(e.t_s))} s`
        : lost ? `${fmtInt(Number(e.samples))} samples never came · t ${fmtT(Number(e.from_t_s))} to ${fmtT(Number(e.to_t_s))} s`
        : `cleared · t = ${fmtT(Number(e.t_s))} s · sample ${fmtInt(Number(e.sample))}`;
      li.append(tag, body);
      const why = this._eventWhy(e);
      if (why) li.append(why);
      list.append(li);
    }
    $("#event-count").textContent = this.events.length ? `(${this.events.length}${this.events.length >= MAX_EVENTS ? ", latest" : ""})` : "";
  }

  /** The event's diagnosis: so far at a detection, the episode's final one at a clear. */
  _eventWhy(e) {
    const d = e.diagnosis;
    if (!d) return null;
    const why = document.createElement("span");
    why.className = "ev-why";
    if (typeof d === "string") { why.textContent = d; return why; } // the server's words
    if (typeof d !== "object") return null;
    const det = e.type === "fault-detected";
    why.dataset.diagnosis = det ? "so-far" : "final";
    why.textContent = `${det ? "diagnosis at detection" : "final diagnosis"}: ${diagnosisLine(d)}`;
    if (d.summary) why.title = String(d.summary);
    if (!det && d.fault && d.summary) {
      const summary = document.createElement("span");
      summary.className = "ev-summary";
      summary.textContent = String(d.summary);
      why.append(summary);
    }
    return why;
  }

  // ── pause / zoom ──────────────────────────────────────────────────────
  setPaused(paused) {
    if (paused && !this.paused && this.ring) {
      this.ring.copyInto(this.frozen);
      const last = this.frozen.lastT();
      this.viewRange = Number.isFinite(last) ? [last - this.windowS, last] : null;
    }
    if (!paused) this.viewRange = null;
    this.paused = paused;
    const b = $("#pause-btn");
    b.setAttribute("aria-pressed", String(paused));
    b.textContent = paused ? "Resume" : "Pause";
    this.dirty = true;
  }

  onUserRange(range) {
    if (!this.ring) return;
    if (!this.paused) this.setPaused(true);
    if (range) this.viewRange = range;
    else {
      const r = this.frozen;
      this.viewRange = r.length ? [r.firstT(), r.lastT()] : null;
    }
    this.dirty = true;
  }

  // ── drawing ───────────────────────────────────────────────────────────
  _loop(now) {
    requestAnimationFrame(this._loop);
    // At most ~12 redraws/s, and never more than half the main thread: a slow
    // machine draws less often instead of falling behind the stream.
    const gap = Math.max(MIN_DRAW_INTERVAL_MS, 2 * this.drawCost);
    if (!this.dirty || !this.visible || now - this.lastDraw < gap || !this.ring) return;
    this.dirty = false;
    this.lastDraw = now;
    const ring = this.paused ? this.frozen : this.ring;
    let xa, xb;
    if (this.paused && this.viewRange) [xa, xb] = this.viewRange;
    else {
      xb = ring.lastT();
      if (!Number.isFinite(xb)) xb = this.windowS;
      xa = xb - this.windowS;
      const first = ring.firstT();
      if (first > xa) { xa = first; xb = first + this.windowS; } // window not yet full: fill from the left
    }
    const t0 = performance.now();
    this.charts.draw(ring, xa, xb, this.events.filter((e) => e.type !== "operating-change" && e.type !== "samples-lost")); // no fault: no marker
    this.drawCost = 0.8 * this.drawCost + 0.2 * (performance.now() - t0);
    if (this.state) this.charts.setSubtitle("statistic", `detector: ${this.state.detector || "–"}`);
  }

  // ── detector settings ─────────────────────────────────────────────────
  renderOptions(name) {
    const box = $("#detector-options");
    box.replaceChildren();
    const opts = this.detectors[name] || {};
    for (const [key, value] of Object.entries(opts)) {
      const label = document.createElement("label");
      label.className = "field block";
      label.textContent = key;
      const input = document.createElement("input");
      input.type = "text";
      input.inputMode = "decimal";
      input.name = key;
      input.value = String(value);
      input.dataset.kind = typeof value;
      input.spellcheck = false;
      label.append(input);
      box.append(label);
    }
    if (!Object.keys(opts).length) {
      const p = document.createElement("p");
      p.className = "muted small";
      p.textContent = "No options.";
      box.append(p);
    }
  }

  _detectorMsg(text, error) {
    const el = $("#detector-msg");
    el.textContent = text;
    el.className = `msg ${error ? "error" : "ok"}`;
  }

  async applyDetector() {
    if (!this.streamId) { this._detectorMsg("No stream selected.", true); return; }
    const detector = $("#detector-select").value;
    const options = {};
    for (const input of $("#detector-options").querySelectorAll("input")) {
      const raw = input.value.trim();
      if (input.dataset.kind === "number") {
        // Send numbers as numbers; anything unparsable goes as typed so the server words the error.
        const num = Number(raw);
        options[input.name] = raw !== "" && Number.isFinite(num) ? num : raw;
      } else if (input.dataset.kind === "boolean") {
        options[input.name] = raw === "true";
      } else {
        options[input.name] = raw;
      }
    }
    this._detectorMsg("Applying…", false);
    try {
      const st = await api("PUT", `/api/streams/${encodeURIComponent(this.streamId)}/detector`, { detector, options });
      $("#detector-select").dataset.synced = detector;
      this.applyState(st);
      this._detectorMsg(`Applied: ${detector}`, false);
    } catch (err) {
      this._detectorMsg(errorText(err), true);
    }
  }
}
