import { Blend } from "./Blend";
import type { Performance, PerformanceFrame } from "./Performance";

type HomotopyParam = number | Record<string, number> | null;

interface Transition {
  kind: "blend" | "hold";
  nT: number;
  order: number;
}

interface Keyframe {
  time: number;
  controls: Record<string, number>;
  /** the same values aligned with the timeline's controlNames (filled at construction) */
  values: Float64Array;
  nS: HomotopyParam;
  nT: HomotopyParam;
  head: [number, number, number] | null;
  transition: Transition;
}

/** A file that is not a valid shiwa timeline: the message names the key and what came. */
export class TimelineFormatError extends Error {
  override name = "TimelineFormatError";
}

const TOP_KEYS = new Set(["format", "version", "fps", "description", "keyframes"]);
const KEY_KEYS = new Set(["time", "controls", "n_s", "n_t", "head", "transition"]);
const TRANSITION_KEYS = new Set(["kind", "n_t", "order"]);

/**
 * A shiwa timeline (docs/timeline.schema.json): keyframes of control values; between two
 * keyframes the next one's weight is R(tau; n_t) of eq. 6 (kind "blend") or a step ("hold").
 * The same evaluation as `shiwa.anim.timeline.Timeline.at`.
 */
export class ShiwaTimeline implements Performance {
  readonly label: string;
  readonly duration: number;
  readonly fps: number | null;
  readonly controlNames: readonly string[];
  readonly unknownNames: readonly string[];
  private readonly keys: Keyframe[];
  /** once any keyframe turns the head, a keyframe without one means straight ahead */
  private readonly headDefault: boolean;
  /** per keyframe pair: whether both n_s (n_t) records have the same regions */
  private readonly sameS: Uint8Array;
  private readonly sameT: Uint8Array;
  private readonly mixS: Record<string, number> = {};
  private readonly mixT: Record<string, number> = {};

  constructor(data: unknown, options: { label?: string; knownControls?: (name: string) => boolean } = {}) {
    const d = ShiwaTimeline.object(data, "timeline");
    for (const k of Object.keys(d)) if (!TOP_KEYS.has(k)) throw new TimelineFormatError(`timeline: unknown key '${k}' (expected one of ${[...TOP_KEYS].join(", ")})`);
    if (d["format"] !== undefined && d["format"] !== "shiwa-timeline") throw new TimelineFormatError(`format: expected 'shiwa-timeline', got ${JSON.stringify(d["format"])}`);
    if (d["version"] !== undefined && d["version"] !== 1) throw new TimelineFormatError(`version: expected 1, got ${JSON.stringify(d["version"])}`);
    const fps = d["fps"];
    if (fps !== undefined && (typeof fps !== "number" || !(fps > 0))) throw new TimelineFormatError(`fps: expected a positive number, got ${JSON.stringify(fps)}`);
    this.fps = typeof fps === "number" ? fps : null;
    const keys = d["keyframes"];
    if (!Array.isArray(keys) || keys.length === 0) throw new TimelineFormatError("keyframes: expected a non-empty array of keyframes");
    this.keys = keys.map((k, i) => ShiwaTimeline.keyframe(k, i));
    for (let i = 1; i < this.keys.length; i++) {
      const a = this.keys[i - 1] as Keyframe;
      const b = this.keys[i] as Keyframe;
      if (!(b.time > a.time)) throw new TimelineFormatError(`keyframes[${i}].time: expected times increasing, got ${b.time} s after ${a.time} s`);
    }
    this.headDefault = this.keys.some((k) => k.head !== null);
    const pairs = (f: (a: Keyframe, b: Keyframe) => boolean) =>
      Uint8Array.from(this.keys.map((k, i) => (i + 1 < this.keys.length && f(k, this.keys[i + 1] as Keyframe) ? 1 : 0)));
    this.sameS = pairs((a, b) => ShiwaTimeline.sameKeys(a.nS, b.nS));
    this.sameT = pairs((a, b) => ShiwaTimeline.sameKeys(a.nT, b.nT));
    this.duration = (this.keys[this.keys.length - 1] as Keyframe).time;
    const names = new Set<string>();
    for (const k of this.keys) for (const n of Object.keys(k.controls)) names.add(n);
    const known = options.knownControls ?? (() => true);
    this.controlNames = [...names];
    for (const k of this.keys) k.values = Float64Array.from(this.controlNames, (n) => k.controls[n] ?? 0);
    this.unknownNames = this.controlNames.filter((n) => !known(n));
    this.label = options.label ?? "timeline";
  }

  createFrame(): PerformanceFrame {
    return { controls: new Float64Array(this.controlNames.length), nS: null, nT: null, head: null };
  }

  sampleInto(time: number, out: PerformanceFrame): void {
    const keys = this.keys;
    let i = -1;
    for (let k = 0; k < keys.length; k++) if ((keys[k] as Keyframe).time <= time) i = k;
    if (i < 0 || i >= keys.length - 1) {
      const k = (i < 0 ? keys[0] : keys[keys.length - 1]) as Keyframe;
      out.controls.set(k.values);
      out.nS = k.nS;
      out.nT = k.nT;
      this.headInto(k.head, k.head, 0, out);
      return;
    }
    const a = keys[i] as Keyframe;
    const b = keys[i + 1] as Keyframe;
    const tau = (time - a.time) / (b.time - a.time);
    const w = ShiwaTimeline.weight(a.transition, tau);
    const c = out.controls;
    for (let j = 0; j < c.length; j++) {
      const x = (1 - w) * (a.values[j] as number) + w * (b.values[j] as number);
      c[j] = Math.min(1, Math.max(0, x));
    }
    out.nS = ShiwaTimeline.mix(a.nS, b.nS, w, this.sameS[i] === 1, this.mixS);
    out.nT = ShiwaTimeline.mix(a.nT, b.nT, w, this.sameT[i] === 1, this.mixT);
    this.headInto(a.head, b.head, w, out);
  }

  /** The next keyframe's weight at normalised time tau (eq. 6, or a step for "hold"). */
  static weight(tr: Transition, tau: number): number {
    if (tr.kind === "hold") return tau >= 1 ? 1 : 0;
    return Blend.value(Math.min(1, Math.max(0, tau)), tr.nT, tr.order);
  }

  private headInto(ha: Keyframe["head"], hb: Keyframe["head"], w: number, out: PerformanceFrame): void {
    if (!this.headDefault) {
      out.head = null;
      return;
    }
    const h = out.head ?? [0, 0, 0];
    for (let c = 0; c < 3; c++) h[c] = (1 - w) * (ha?.[c] ?? 0) + w * (hb?.[c] ?? 0);
    out.head = h;
  }

  /** (1 - w) a + w b for numbers or same-keyed records, else a held (as Python's `_mix`).
   * `sameKeys` is precomputed per keyframe pair, so sampling allocates nothing. */
  private static mix(a: HomotopyParam, b: HomotopyParam, w: number, sameKeys: boolean, scratch: Record<string, number>): HomotopyParam {
    if (w <= 0) return a;
    if (w >= 1) return b;
    if (typeof a === "number" && typeof b === "number") return (1 - w) * a + w * b;
    if (sameKeys && a !== null && b !== null && typeof a === "object" && typeof b === "object") {
      for (const k in scratch) if (!(k in a)) delete scratch[k];
      for (const k in a) scratch[k] = (1 - w) * (a[k] as number) + w * (b[k] as number);
      return scratch;
    }
    return a;
  }

  private static sameKeys(a: HomotopyParam, b: HomotopyParam): boolean {
    if (a === null || b === null || typeof a !== "object" || typeof b !== "object") return false;
    const ka = Object.keys(a);
    return ka.length === Object.keys(b).length && ka.every((k) => k in b);
  }

  private static object(x: unknown, where: string): Record<string, unknown> {
    if (x === null || typeof x !== "object" || Array.isArray(x)) throw new TimelineFormatError(`${where}: expected an object, got ${Array.isArray(x) ? "an array" : typeof x}`);
    return x as Record<string, unknown>;
  }

  private static number(x: unknown, where: string, min = -Infinity, max = Infinity): number {
    if (typeof x !== "number" || !Number.isFinite(x)) throw new TimelineFormatError(`${where}: expected a finite number, got ${JSON.stringify(x)}`);
    if (x < min || x > max) throw new TimelineFormatError(`${where}: expected a number in [${min}, ${max}], got ${x}`);
    return x;
  }

  private static homotopy(x: unknown, where: string): HomotopyParam {
    if (x === undefined || x === null) return null;
    if (typeof x === "number") return ShiwaTimeline.number(x, where, -1);
    const o = ShiwaTimeline.object(x, where);
    const out: Record<string, number> = {};
    for (const [k, v] of Object.entries(o)) out[k] = ShiwaTimeline.number(v, `${where}.${k}`, -1);
    return out;
  }

  private static keyframe(x: unknown, i: number): Keyframe {
    const where = `keyframes[${i}]`;
    const d = ShiwaTimeline.object(x, where);
    for (const k of Object.keys(d)) if (!KEY_KEYS.has(k)) throw new TimelineFormatError(`${where}: unknown key '${k}' (expected one of ${[...KEY_KEYS].join(", ")})`);
    const time = ShiwaTimeline.number(d["time"], `${where}.time`, 0);
    const controls: Record<string, number> = {};
    if (d["controls"] !== undefined) {
      for (const [k, v] of Object.entries(ShiwaTimeline.object(d["controls"], `${where}.controls`))) controls[k] = ShiwaTimeline.number(v, `${where}.controls.${k}`, 0, 1);
    }
    let head: [number, number, number] | null = null;
    if (d["head"] !== undefined && d["head"] !== null) {
      const h = d["head"];
      if (!Array.isArray(h) || h.length !== 3) throw new TimelineFormatError(`${where}.head: expected [yaw, pitch, roll] radians, got ${JSON.stringify(h)}`);
      head = [ShiwaTimeline.number(h[0], `${where}.head[0]`), ShiwaTimeline.number(h[1], `${where}.head[1]`), ShiwaTimeline.number(h[2], `${where}.head[2]`)];
    }
    return { time, controls, values: new Float64Array(0), nS: ShiwaTimeline.homotopy(d["n_s"], `${where}.n_s`), nT: ShiwaTimeline.homotopy(d["n_t"], `${where}.n_t`), head, transition: ShiwaTimeline.transition(d["transition"], `${where}.transition`) };
  }

  private static transition(x: unknown, where: string): Transition {
    if (x === undefined || x === null || x === "blend") return { kind: "blend", nT: 0, order: 2 };
    if (x === "hold") return { kind: "hold", nT: 0, order: 2 };
    const d = ShiwaTimeline.object(x, where);
    for (const k of Object.keys(d)) if (!TRANSITION_KEYS.has(k)) throw new TimelineFormatError(`${where}: unknown key '${k}'`);
    const kind = d["kind"] ?? "blend";
    if (kind !== "blend" && kind !== "hold") throw new TimelineFormatError(`${where}.kind: expected 'blend' or 'hold', got ${JSON.stringify(kind)}`);
    const nT = d["n_t"] === undefined ? 0 : ShiwaTimeline.number(d["n_t"], `${where}.n_t`, -1);
    const order = d["order"] === undefined ? 2 : ShiwaTimeline.number(d["order"], `${where}.order`, 1);
    if (!Number.isInteger(order)) throw new TimelineFormatError(`${where}.order: expected an integer >= 1, got ${order}`);
    return { kind, nT, order };
  }
}
