import { Euler, Quaternion } from "three";

/**
 * A playout buffer keyed by the sender's capture timestamps. Frames are played `delay` ms
 * behind the newest sender time seen, in the sender's clock mapped onto the local one:
 *
 *   transit = arrival (local ms) - capture (sender ms)       (per frame)
 *   offset  = min transit over the recent frames            (clock offset + the fastest path)
 *   jitter  = RFC 3550's running mean of |transit_i - transit_i-1| (gain 1/16)
 *   target  = clamp(interval + 4 jitter, minDelay, maxDelay) (50-200 ms), eased toward
 *   play at sender time = now - offset - delay
 *
 * Between the two frames around the play time the weights are interpolated linearly and the
 * head and eye rotations are slerped (as quaternions of yaw about Y, pitch about X, roll
 * about Z). Past the newest frame it holds it. Frames older than the newest (a reordering)
 * are dropped and counted. No allocation per frame: entries are preallocated.
 */

export interface JitterBufferOptions {
  /** ms: the smallest and largest playout delay */
  minDelay?: number;
  maxDelay?: number;
  /** frames kept (a ring) */
  capacity?: number;
}

export const JITTER_BUFFER_DEFAULTS: Required<JitterBufferOptions> = { minDelay: 50, maxDelay: 200, capacity: 64 };

interface Entry {
  seq: number;
  /** sender ms */
  time: number;
  values: Float64Array;
  head: Float64Array;
  gaze: Float64Array;
}

export type PlayState = "empty" | "playing" | "holding";

const _qa = new Quaternion();
const _qb = new Quaternion();
const _euler = new Euler(0, 0, 0, "YXZ");

/** slerp of two (yaw, pitch, roll) rotations at w, written into out[at..at+2] */
function slerpAngles(a: Float64Array, ai: number, b: Float64Array, bi: number, w: number, roll: boolean, out: Float64Array, at: number): void {
  _euler.set(a[ai + 1] as number, a[ai] as number, roll ? (a[ai + 2] as number) : 0, "YXZ");
  _qa.setFromEuler(_euler);
  _euler.set(b[bi + 1] as number, b[bi] as number, roll ? (b[bi + 2] as number) : 0, "YXZ");
  _qb.setFromEuler(_euler);
  _qa.slerp(_qb, w);
  _euler.setFromQuaternion(_qa, "YXZ");
  out[at] = _euler.y;
  out[at + 1] = _euler.x;
  if (roll) out[at + 2] = _euler.z;
}

export class JitterBuffer {
  readonly options: Required<JitterBufferOptions>;
  readonly channels: number;
  private readonly ring: Entry[];
  private count = 0;
  private next = 0;
  private lastSeq = -1;
  private readonly transits = new Float64Array(128);
  private transitCount = 0;
  private lastTransit = NaN;
  /** ms: the estimated clock offset (min transit), jitter, frame interval and current delay */
  offset = NaN;
  jitter = 0;
  interval = 1000 / 60;
  delay: number;
  private lastSample = -1;
  /** counts: frames in, dropped as late/reordered */
  received = 0;
  late = 0;

  constructor(channels: number, options: JitterBufferOptions = {}) {
    this.options = { ...JITTER_BUFFER_DEFAULTS, ...options };
    this.channels = channels;
    this.delay = this.options.minDelay;
    this.ring = Array.from({ length: this.options.capacity }, () => ({
      seq: -1, time: 0, values: new Float64Array(channels), head: new Float64Array(3), gaze: new Float64Array(4),
    }));
  }

  reset(): void {
    this.count = 0;
    this.next = 0;
    this.lastSeq = -1;
    this.transitCount = 0;
    this.lastTransit = NaN;
    this.offset = NaN;
    this.jitter = 0;
    this.delay = this.options.minDelay;
    this.lastSample = -1;
  }

  private newest(): Entry | null {
    if (this.count === 0) return null;
    return this.ring[(this.next - 1 + this.ring.length) % this.ring.length] as Entry;
  }

  /** Add a frame: `time` sender ms, `arrival` local ms. False if it was late (dropped). */
  push(seq: number, time: number, values: ArrayLike<number>, head: ArrayLike<number> | null, gaze: ArrayLike<number> | null, arrival: number): boolean {
    const last = this.newest();
    if (seq <= this.lastSeq || (last !== null && time <= last.time)) {
      this.late++;
      return false;
    }
    if (last !== null) this.interval += (Math.min(500, time - last.time) - this.interval) / 16;
    this.lastSeq = seq;
    this.received++;
    const e = this.ring[this.next] as Entry;
    e.seq = seq;
    e.time = time;
    for (let i = 0; i < this.channels; i++) e.values[i] = (values[i] as number | undefined) ?? 0;
    for (let i = 0; i < 3; i++) e.head[i] = head === null ? 0 : (head[i] as number);
    for (let i = 0; i < 4; i++) e.gaze[i] = gaze === null ? 0 : (gaze[i] as number);
    this.next = (this.next + 1) % this.ring.length;
    this.count = Math.min(this.count + 1, this.ring.length);
    const transit = arrival - time;
    if (!Number.isNaN(this.lastTransit)) this.jitter += (Math.abs(transit - this.lastTransit) - this.jitter) / 16;
    this.lastTransit = transit;
    this.transits[this.transitCount++ % this.transits.length] = transit;
    let min = Infinity;
    const k = Math.min(this.transitCount, this.transits.length);
    for (let i = 0; i < k; i++) min = Math.min(min, this.transits[i] as number);
    this.offset = min;
    return true;
  }

  /** ms the delay aims at now: the frame interval plus four times the jitter, in range. */
  get target(): number {
    const { minDelay, maxDelay } = this.options;
    return Math.min(maxDelay, Math.max(minDelay, this.interval + 4 * this.jitter));
  }

  /** frames not yet played */
  get depth(): number {
    const t = this.lastPlayTime;
    let n = 0;
    for (let i = 0; i < this.count; i++) if ((this.ring[i] as Entry).time > t) n++;
    return n;
  }

  private lastPlayTime = -Infinity;

  /** ms since the newest frame's sender time, at the play point (how far past the stream we are) */
  behind(now: number): number {
    const last = this.newest();
    if (last === null) return Infinity;
    return now - this.offset - this.delay - last.time;
  }

  /**
   * The stream at local time `now` (ms): values into `values` (channels), the head's yaw,
   * pitch, roll into `head` and the gaze into `gaze`. Returns what it did.
   */
  sample(now: number, values: Float64Array, head: Float64Array, gaze: Float64Array): PlayState {
    const last = this.newest();
    if (last === null) return "empty";
    const dt = this.lastSample < 0 ? 0 : Math.min(0.25, (now - this.lastSample) / 1000);
    this.lastSample = now;
    this.delay += (this.target - this.delay) * Math.min(1, dt * 2); // eased: no jumps in the play point
    const t = now - this.offset - this.delay;
    this.lastPlayTime = t;
    // the newest frame at or before t, and the one after it
    let a: Entry | null = null;
    let b: Entry | null = null;
    for (let i = 0; i < this.count; i++) {
      const e = this.ring[i] as Entry;
      if (e.time <= t && (a === null || e.time > a.time)) a = e;
      if (e.time > t && (b === null || e.time < b.time)) b = e;
    }
    if (a === null) a = b ?? last; // before the first frame: show the oldest
    if (b === null || a === b) {
      values.set(a.values);
      head.set(a.head);
      gaze.set(a.gaze);
      return a === last && t > last.time ? "holding" : "playing";
    }
    const w = Math.min(1, Math.max(0, (t - a.time) / (b.time - a.time)));
    for (let i = 0; i < this.channels; i++) values[i] = (a.values[i] as number) + w * ((b.values[i] as number) - (a.values[i] as number));
    slerpAngles(a.head, 0, b.head, 0, w, true, head, 0);
    slerpAngles(a.gaze, 0, b.gaze, 0, w, false, gaze, 0);
    slerpAngles(a.gaze, 2, b.gaze, 2, w, false, gaze, 2);
    return "playing";
  }
}
