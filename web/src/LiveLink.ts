import { JitterBuffer } from "./JitterBuffer";
import { OneEuro } from "./OneEuro";
import type { Performance, PerformanceFrame } from "./Performance";
import { decode, ProtocolError, type SchemaMessage } from "./Protocol";

/**
 * The viewer as a receiver of a live room (`?room=R&token=T`): a WebSocket to `/live/R`, a
 * jitter buffer keyed by the sender's timestamps, One-Euro filtering per channel group (light
 * on the eyes, heavier on the head), and a stalled state: when frames stop the face holds,
 * then eases to neutral with an idle blink, and `state` is "stalled". Reconnects with
 * jittered exponential backoff; a refusal (close codes 4400-4499) stops it with the reason.
 *
 * It is a `Performance` of endless duration: the viewer samples it every frame.
 */

export interface LiveLinkOptions {
  /** ms without a frame before the stream counts as stalled; a slow stream (a sender tracking
   * at a few frames a second) stalls only after three of its own frame intervals, up to
   * `stallMax` */
  stallAfter?: number;
  stallMax?: number;
  /** ms the last frame is held after the stall, then ms of the ease to neutral */
  hold?: number;
  ease?: number;
  /** ms between idle blinks while stalled */
  blinkEvery?: number;
  /** reconnect backoff: first and largest delay, ms (times 0.5-1.5) */
  retryMin?: number;
  retryMax?: number;
  /** One-Euro settings per group */
  face?: { minCutoff: number; beta: number };
  eyes?: { minCutoff: number; beta: number };
  head?: { minCutoff: number; beta: number };
}

export const LIVE_LINK_DEFAULTS: Required<LiveLinkOptions> = {
  stallAfter: 500, stallMax: 3000, hold: 1000, ease: 1500, blinkEvery: 4000, retryMin: 250, retryMax: 5000,
  face: { minCutoff: 2.0, beta: 0.5 }, eyes: { minCutoff: 4.0, beta: 1.0 }, head: { minCutoff: 0.8, beta: 0.2 },
};

export type LiveState = "connecting" | "waiting" | "live" | "stalled" | "refused";

/** gaze angles drive these actuators (as shiwa.anim.capture reads Live Link Face's eye angles) */
const GAZE = ["eye_look_out_left", "eye_look_in_left", "eye_look_up_left", "eye_look_down_left",
  "eye_look_out_right", "eye_look_in_right", "eye_look_up_right", "eye_look_down_right"] as const;
const BLINK = ["eyeBlinkLeft", "eyeBlinkRight"] as const;
const EYE_MAX = (30 * Math.PI) / 180;

function isEyeName(n: string): boolean {
  return /^eye|^eye_|blink|lid/i.test(n);
}

export class LiveLink implements Performance {
  readonly options: Required<LiveLinkOptions>;
  readonly url: string;
  label: string;
  readonly duration = Infinity;
  controlNames: string[] = [];
  unknownNames: string[] = [];
  state: LiveState = "connecting";
  refusal: string | null = null;
  schema: SchemaMessage | null = null;
  /** called when a new stream starts (its names change): re-`play` this performance */
  onSchema: ((link: LiveLink) => void) | null = null;
  /** counts and measures for the overlay */
  readonly stats = { frames: 0, fps: 0, latencyMs: NaN, lossPct: 0, bufferMs: 0, depth: 0, reconnects: 0, late: 0 };
  private ws: WebSocket | null = null;
  private buffer: JitterBuffer | null = null;
  private values = new Float64Array(0);
  private readonly head = new Float64Array(3);
  private readonly gaze = new Float64Array(4);
  private faceFilter = new OneEuro(0);
  private eyeFilter = new OneEuro(0);
  private readonly headFilter: OneEuro;
  private faceIndex = new Int32Array(0);
  private eyeIndex = new Int32Array(0);
  private faceScratch = new Float64Array(0);
  private eyeScratch = new Float64Array(0);
  private lastArrival = -1;
  /** the stream's frame interval, ms (an average of the gaps between arrivals; -1: none yet) */
  private interval = -1;
  private lastSample = -1;
  private firstSeq = -1;
  private lastSeq = -1;
  private fpsCount = 0;
  private fpsStart = -1;
  private retries = 0;
  private closed = false;
  private readonly known: (name: string) => boolean;

  constructor(url: string, options: LiveLinkOptions & { label?: string; knownControls?: (name: string) => boolean } = {}) {
    this.options = { ...LIVE_LINK_DEFAULTS, ...options };
    this.url = url;
    this.label = options.label ?? "live";
    this.known = options.knownControls ?? (() => true);
    this.headFilter = new OneEuro(3, this.options.head);
  }

  /** ws(s)://host/live/ROOM?token=T for the page at `location` */
  static roomUrl(location: { protocol: string; host: string; pathname: string }, room: string, token: string): string {
    const scheme = location.protocol === "https:" ? "wss:" : "ws:";
    const base = location.pathname.replace(/[^/]*$/, "");
    return `${scheme}//${location.host}${base}live/${encodeURIComponent(room)}?token=${encodeURIComponent(token)}`;
  }

  connect(): void {
    if (this.closed) return;
    this.state = this.schema === null ? "connecting" : "stalled";
    const ws = new WebSocket(this.url);
    ws.binaryType = "arraybuffer";
    this.ws = ws;
    ws.onopen = () => {
      this.retries = 0;
      if (this.schema === null) this.state = "waiting";
    };
    ws.onmessage = (e: MessageEvent) => {
      if (e.data instanceof ArrayBuffer) this.receive(e.data, performance.now(), Date.now());
    };
    ws.onclose = (e: CloseEvent) => {
      this.ws = null;
      if (this.closed) return;
      if (e.code >= 4400 && e.code < 4500 && e.code !== 4408) {
        this.state = "refused";
        this.refusal = `${e.code} ${e.reason}`;
        return;
      }
      const { retryMin, retryMax } = this.options;
      const delay = Math.min(retryMax, retryMin * 2 ** this.retries++) * (0.5 + Math.random());
      this.stats.reconnects++;
      setTimeout(() => this.connect(), delay);
    };
  }

  close(): void {
    this.closed = true;
    this.ws?.close();
  }

  /** One message from the relay (`now`: performance.now(), `wall`: Date.now(), both ms). */
  receive(data: ArrayBuffer, now: number, wall: number): void {
    let m;
    try {
      m = decode(data);
    } catch (e) {
      if (e instanceof ProtocolError) return; // a relay never forwards these; ignore rather than fail
      throw e;
    }
    if (m.kind === "schema") {
      if (this.schema === null || this.schema.stream !== m.stream || this.schema.names.join("\u0000") !== m.names.join("\u0000")) this.start(m);
      return;
    }
    if (m.kind === "end" || this.schema === null || m.stream !== this.schema.stream || this.buffer === null) return;
    const timeMs = m.timeUs / 1000;
    if (this.buffer.push(m.seq, timeMs, m.values, m.head, m.gaze, now)) {
      if (this.firstSeq < 0) this.firstSeq = m.seq;
      this.lastSeq = m.seq;
      this.stats.frames++;
      const gap = this.lastArrival < 0 ? -1 : now - this.lastArrival;
      // an outage is not the stream's pace: gaps past the longest stall are left out
      if (gap >= 0 && gap < this.options.stallMax) this.interval = this.interval < 0 ? gap : this.interval + (gap - this.interval) / 8;
      this.lastArrival = now;
      const age = wall - timeMs; // valid where the sender's clock is synchronised with this one
      this.stats.latencyMs = Number.isNaN(this.stats.latencyMs) ? age : this.stats.latencyMs + (age - this.stats.latencyMs) / 16;
      if (this.fpsStart < 0) this.fpsStart = now;
      this.fpsCount++;
      if (now - this.fpsStart >= 1000) {
        this.stats.fps = (this.fpsCount * 1000) / (now - this.fpsStart);
        this.fpsStart = now;
        this.fpsCount = 0;
      }
      const expected = this.lastSeq - this.firstSeq + 1;
      this.stats.lossPct = expected > 0 ? Math.max(0, 100 * (1 - this.buffer.received / expected)) : 0;
    }
    this.stats.late = this.buffer.late;
  }

  private start(s: SchemaMessage): void {
    this.schema = s;
    this.label = `live: ${s.names.length} names${s.head ? ", head" : ""}${s.gaze ? ", gaze" : ""}`;
    const names = [...s.names];
    // the extra channels: gaze angles as eye_look_* actuators, the idle blink
    const extra = [...(s.gaze ? GAZE : []), ...BLINK.filter((b) => !names.includes(b))];
    this.controlNames = [...names, ...extra];
    this.unknownNames = s.names.filter((n) => !this.known(n));
    this.values = new Float64Array(this.controlNames.length);
    this.buffer = new JitterBuffer(s.names.length);
    const eyes: number[] = [];
    const face: number[] = [];
    s.names.forEach((n, i) => (isEyeName(n) ? eyes : face).push(i));
    this.eyeIndex = Int32Array.from(eyes);
    this.faceIndex = Int32Array.from(face);
    this.eyeScratch = new Float64Array(eyes.length + 4);
    this.faceScratch = new Float64Array(face.length);
    this.eyeFilter = new OneEuro(eyes.length + 4, this.options.eyes);
    this.faceFilter = new OneEuro(face.length, this.options.face);
    this.headFilter.reset();
    this.firstSeq = this.lastSeq = -1;
    this.interval = -1;
    this.state = "waiting";
    this.onSchema?.(this);
  }

  /** ms of silence after which the stream counts as stalled: `stallAfter`, or three of the
   * stream's own frame intervals where it is slower, at most `stallMax` */
  get stallAfter(): number {
    const { stallAfter, stallMax } = this.options;
    return this.interval < 0 ? stallAfter : Math.min(stallMax, Math.max(stallAfter, 3 * this.interval));
  }

  createFrame(): PerformanceFrame {
    return { controls: new Float64Array(this.controlNames.length), nS: null, nT: null, head: [0, 0, 0] };
  }

  /** The stream now (the viewer's `time` is ignored: the clock is the sender's, mapped). */
  sampleInto(_time: number, out: PerformanceFrame): void {
    const now = performance.now();
    const dt = this.lastSample < 0 ? 0 : (now - this.lastSample) / 1000;
    this.lastSample = now;
    const buffer = this.buffer;
    const s = this.schema;
    const v = this.values;
    if (buffer === null || s === null) {
      out.controls.fill(0);
      out.head = null;
      return;
    }
    const n = s.names.length;
    const raw = v.subarray(0, n);
    const played = buffer.sample(now, raw, this.head, this.gaze);
    this.stats.bufferMs = buffer.delay;
    this.stats.depth = buffer.depth;
    const silent = this.lastArrival < 0 ? Infinity : now - this.lastArrival;
    const stallAfter = this.stallAfter;
    if (played !== "empty" && silent < stallAfter) this.state = "live";
    else if (played !== "empty" && this.state !== "refused") this.state = "stalled";
    // filters: face, eyes (with the gaze angles), head
    for (let k = 0; k < this.faceIndex.length; k++) this.faceScratch[k] = raw[this.faceIndex[k] as number] as number;
    this.faceFilter.filter(this.faceScratch, dt);
    for (let k = 0; k < this.faceIndex.length; k++) raw[this.faceIndex[k] as number] = this.faceScratch[k] as number;
    const ne = this.eyeIndex.length;
    for (let k = 0; k < ne; k++) this.eyeScratch[k] = raw[this.eyeIndex[k] as number] as number;
    for (let k = 0; k < 4; k++) this.eyeScratch[ne + k] = this.gaze[k] as number;
    this.eyeFilter.filter(this.eyeScratch, dt);
    for (let k = 0; k < ne; k++) raw[this.eyeIndex[k] as number] = Math.min(1, Math.max(0, this.eyeScratch[k] as number));
    for (let k = 0; k < 4; k++) this.gaze[k] = this.eyeScratch[ne + k] as number;
    this.headFilter.filter(this.head, dt);
    // stalled: hold, then ease to neutral with an idle blink
    let keep = 1;
    let blink = 0;
    if (this.state === "stalled") {
      const since = silent - stallAfter;
      const e = Math.min(1, Math.max(0, (since - this.options.hold) / this.options.ease));
      keep = 1 - e * e * (3 - 2 * e);
      const phase = since % this.options.blinkEvery;
      if (e > 0 && phase < 180) blink = Math.sin((Math.PI * phase) / 180);
    }
    for (let i = 0; i < n; i++) out.controls[i] = (raw[i] as number) * keep;
    let at = n;
    if (s.gaze) {
      const [yl, pl, yr, pr] = this.gaze as unknown as [number, number, number, number];
      const put = (x: number) => (out.controls[at++] = Math.min(1, Math.abs(x) / EYE_MAX) * keep);
      put(yl > 0 ? yl : 0); put(yl < 0 ? yl : 0); put(pl < 0 ? pl : 0); put(pl > 0 ? pl : 0);
      put(yr < 0 ? yr : 0); put(yr > 0 ? yr : 0); put(pr < 0 ? pr : 0); put(pr > 0 ? pr : 0);
    }
    for (let i = at; i < this.controlNames.length; i++) out.controls[i] = blink;
    for (let k = 0; k < BLINK.length; k++) {
      const i = s.names.indexOf(BLINK[k] as string);
      if (i >= 0) out.controls[i] = Math.max(out.controls[i] as number, blink);
    }
    if (s.head && out.head !== null) {
      out.head[0] = (this.head[0] as number) * keep;
      out.head[1] = (this.head[1] as number) * keep;
      out.head[2] = (this.head[2] as number) * keep;
    } else if (!s.head) out.head = null;
  }

  /** One line for the overlay. */
  describe(): string {
    if (this.state === "refused") return `live: refused (${this.refusal ?? ""})`;
    if (this.state === "connecting") return "live: connecting…";
    if (this.state === "waiting") return "live: waiting for the sender…";
    const st = this.stats;
    const latency = Number.isNaN(st.latencyMs) ? "–" : `${st.latencyMs.toFixed(0)} ms`;
    const stalled = this.state === "stalled" ? "stream stalled · " : "";
    return `${stalled}live ${st.fps.toFixed(0)} fps · latency ${latency} · loss ${st.lossPct.toFixed(1)} % · buffer ${st.bufferMs.toFixed(0)} ms (${st.depth})`;
  }
}
