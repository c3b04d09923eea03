// Preallocated ring buffers of parallel sample columns (Float64Array each).
// Memory is fixed at construction: pushing more than `capacity` samples
// overwrites the oldest ones. Logical index 0 is the oldest sample held.

export const DECISION_CODE = { calibrating: 0, normal: 1, fault: 2 };

// Per-sample keys that hold names, not numbers: not kept in a column.
const TEXT_KEYS = new Set(["channel"]);

// The columns: the server's frame keys (GET /api/vocabulary), set once at start.
export let SERIES_KEYS = [];

/** Take the column keys from the vocabulary's `frame_keys` ({key: unit}, in frame order). */
export function setFrameKeys(frameKeys) {
  SERIES_KEYS = Object.keys(frameKeys || {}).filter((k) => !TEXT_KEYS.has(k));
}

export class Ring {
  constructor(capacity, keys = SERIES_KEYS) {
    this.capacity = Math.max(16, Math.ceil(capacity));
    this.keys = keys;
    this.cols = {};
    for (const k of keys) this.cols[k] = new Float64Array(this.capacity);
    this.head = 0; // physical index of the oldest sample
    this.length = 0;
    this.present = {}; // key -> whether the source sends it (not null as a whole)
  }

  clear() { this.head = 0; this.length = 0; }

  /** Append a frame of parallel arrays (null entries -> NaN). Returns samples added. */
  push(frame) {
    const t = frame.t;
    if (!t || !t.length) return 0;
    const n = t.length, cap = this.capacity;
    const skip = n > cap ? n - cap : 0; // only the last `cap` samples can survive
    const p0 = (this.head + this.length + skip) % cap;
    for (const k of this.keys) {
      const col = this.cols[k];
      const src = k === "decision" ? frame.decision ?? frame.state : frame[k];
      const has = Array.isArray(src) || ArrayBuffer.isView(src);
      this.present[k] = has;
      let p = p0;
      if (!has) {
        for (let i = skip; i < n; i++) { col[p] = NaN; if (++p === cap) p = 0; }
      } else if (k === "decision") {
        for (let i = skip; i < n; i++) {
          const c = DECISION_CODE[src[i]];
          col[p] = c === undefined ? NaN : c;
          if (++p === cap) p = 0;
        }
      } else {
        for (let i = skip; i < n; i++) {
          const v = src[i];
          col[p] = v === null || v === undefined ? NaN : v === true ? 1 : v === false ? 0 : v;
          if (++p === cap) p = 0;
        }
      }
    }
    const total = this.length + n;
    if (total > cap) {
      this.head = (this.head + total - cap) % cap;
      this.length = cap;
    } else {
      this.length = total;
    }
    return n;
  }

  /** Value of column `key` at logical index i. */
  at(key, i) { return this.cols[key][(this.head + i) % this.capacity]; }

  firstT() { return this.length ? this.at("t", 0) : NaN; }
  lastT() { return this.length ? this.at("t", this.length - 1) : NaN; }

  /** Smallest logical index whose t >= x (length if none). */
  lowerBound(x) {
    let lo = 0, hi = this.length;
    const T = this.cols.t, h = this.head, cap = this.capacity;
    while (lo < hi) {
      const mid = (lo + hi) >>> 1;
      if (T[(h + mid) % cap] < x) lo = mid + 1; else hi = mid;
    }
    return lo;
  }

  /** Copy all contents into `other` (same capacity and keys); no allocation. */
  copyInto(other) {
    for (const k of this.keys) other.cols[k].set(this.cols[k]);
    other.head = this.head;
    other.length = this.length;
    other.present = { ...this.present };
    return other;
  }
}
