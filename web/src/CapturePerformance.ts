import type { Performance, PerformanceFrame } from "./Performance";

/** A capture file that cannot be read as it stands: the message names the line and column. */
export class CaptureFormatError extends Error {
  override name = "CaptureFormatError";
}

/** Frame rates a Live Link Face timecode's frame field is checked against (as shiwa.anim.capture). */
const STANDARD_FPS = [24, 25, 30, 48, 50, 60, 120];
const ANGLE_COLUMNS = ["HeadYaw", "HeadPitch", "HeadRoll"];
const EYE_COLUMNS = ["LeftEyeYaw", "LeftEyePitch", "RightEyeYaw", "RightEyePitch"];
const LIVE_LINK_EXTRA = new Set(["Timecode", "BlendShapeCount", ...ANGLE_COLUMNS, "LeftEyeRoll", "RightEyeRoll", ...EYE_COLUMNS]);
const TIMECODE = /^\s*(\d{1,2}):(\d{2}):(\d{2})[:;](\d+(?:\.\d*)?)\s*$/;
const TOLERANCE = 1e-3;
const EYE_MAX_ANGLE = (30 * Math.PI) / 180;

/** A capture as arrays: what both readers produce. */
interface CaptureData {
  times: Float64Array;
  names: string[];
  /** (N, C) float32 values per frame for `names` (as shiwa.anim.capture holds them) */
  values: Float32Array;
  /** (N, 3) head angles, or null; `hasHead[i]` says whether frame i carries one */
  heads: Float64Array | null;
  hasHead: Uint8Array | null;
  fps: number;
  source: "livelinkface" | "csv" | "json";
  unknown: string[];
}

export interface CaptureOptions {
  /** the capture's frame rate; Live Link Face: inferred from the timecodes when absent */
  fps?: number;
  /** whether the rig knows a control name (columns it does not know are reported, then ignored) */
  knownControls?: (name: string) => boolean;
  label?: string;
}

/**
 * A captured performance read in the browser, the same reading as `shiwa.anim.capture`:
 * a Live Link Face CSV (`Timecode,BlendShapeCount,EyeBlinkLeft,...`, columns matched by name,
 * ARKit names lower-camel-cased, head angles in radians, the eye angles turned into gaze when
 * they are not all zero) or a plain CSV with a `time` column (seconds) and control-name columns.
 * Plain JSON (`{"fps", "frames": [...]}` or a list of frames, each flat or `{time, head,
 * controls}`) is read by `fromJson`. Between frames the values are interpolated linearly;
 * outside, the first / last frame holds.
 */
export class CapturePerformance implements Performance {
  readonly label: string;
  readonly duration: number;
  readonly fps: number;
  readonly times: Float64Array;
  readonly controlNames: readonly string[];
  readonly unknownNames: readonly string[];
  /** (N, C) float32 values per frame for controlNames */
  private readonly values: Float32Array;
  /** (N, 3) head angles, or null */
  private readonly heads: Float64Array | null;
  private readonly hasHead: Uint8Array | null;
  readonly source: "livelinkface" | "csv" | "json";

  private constructor(data: CaptureData, label: string) {
    this.label = label;
    const t0 = data.times[0] as number;
    this.times = data.times.map((t) => t - t0);
    this.values = data.values;
    this.heads = data.heads;
    this.hasHead = data.hasHead;
    this.controlNames = data.names;
    this.unknownNames = data.unknown;
    this.duration = this.times[this.times.length - 1] as number;
    this.fps = data.fps;
    this.source = data.source;
  }

  /** A Live Link Face CSV or a plain CSV with a `time` column. */
  static fromCsv(text: string, options: CaptureOptions = {}): CapturePerformance {
    const label = options.label ?? "capture";
    const lines = text.replace(/^\uFEFF/, "").split(/\r?\n/);
    const header = CapturePerformance.cells(lines[0] ?? "");
    if (header.length === 0 || (header.length === 1 && header[0] === "")) throw new CaptureFormatError(`${label}: empty file`);
    const dup = header.filter((h, i) => header.indexOf(h) !== i);
    if (dup.length > 0) throw new CaptureFormatError(`${label}: line 1: duplicate columns ${JSON.stringify([...new Set(dup)])}`);
    const col = new Map(header.map((h, i) => [h, i]));
    const live = col.has("Timecode");
    if (!live && !col.has("time") && options.fps === undefined) {
      throw new CaptureFormatError(`${label}: line 1: expected a 'Timecode' (Live Link Face) or 'time' column, got ${JSON.stringify(header.slice(0, 4))}...`);
    }
    const known = options.knownControls ?? (() => true);
    const nameOf = (h: string): string => (live ? h.charAt(0).toLowerCase() + h.slice(1) : h);
    const shapeColumns = header.filter((h) => !(live ? LIVE_LINK_EXTRA.has(h) : h === "time" || h.startsWith("head_")));
    const unknown = shapeColumns.filter((h) => !known(nameOf(h)));
    const used = shapeColumns.filter((h) => known(nameOf(h)));
    const headCols = live ? ANGLE_COLUMNS : ["head_yaw", "head_pitch", "head_roll"];
    const hasHead = headCols.every((c) => col.has(c));
    const hasEyes = live && EYE_COLUMNS.every((c) => col.has(c));
    if (options.fps !== undefined && !(options.fps > 0)) throw new CaptureFormatError(`fps: expected a positive frame rate, got ${options.fps}`);

    const rows: Array<{ line: number; time: number[]; controls: Float64Array; head: number[] | null; eye: number[] | null }> = [];
    for (let li = 1; li < lines.length; li++) {
      const raw = lines[li] ?? "";
      if (raw.trim() === "") continue;
      const cells = CapturePerformance.cells(raw);
      const where = `${label}: line ${li + 1}`;
      if (cells.length !== header.length) throw new CaptureFormatError(`${where}: expected ${header.length} cells, got ${cells.length}`);
      const cell = (name: string): number => CapturePerformance.number(cells[col.get(name) ?? -1], `${where}: ${name}`);
      let time: number[];
      if (live) {
        const m = TIMECODE.exec(cells[col.get("Timecode") ?? 0] ?? "");
        if (m === null) throw new CaptureFormatError(`${where}: Timecode: expected HH:MM:SS:FF.fff, got ${JSON.stringify(cells[col.get("Timecode") ?? 0])}`);
        time = [Number(m[1]), Number(m[2]), Number(m[3]), Number(m[4])];
        if ((time[1] as number) >= 60 || (time[2] as number) >= 60) throw new CaptureFormatError(`${where}: Timecode: minutes and seconds must be < 60`);
        if (options.fps !== undefined && (time[3] as number) >= options.fps) throw new CaptureFormatError(`${where}: Timecode: frame ${time[3]} is not below the frame rate ${options.fps}`);
      } else {
        time = [col.has("time") ? cell("time") : rows.length / (options.fps ?? 30)];
      }
      const controls = new Float64Array(used.length);
      used.forEach((h, k) => {
        const x = cell(h);
        if (x < -TOLERANCE || x > 1 + TOLERANCE) throw new CaptureFormatError(`${where}: ${h}: expected a value in [0, 1], got ${x}`);
        controls[k] = Math.min(1, Math.max(0, x));
      });
      const angle = (c: string): number => {
        const a = cell(c);
        if (Math.abs(a) > Math.PI) throw new CaptureFormatError(`${where}: ${c}: ${a} is not a head or eye angle (|angle| > pi rad)`);
        return a;
      };
      rows.push({ line: li + 1, time, controls, head: hasHead ? headCols.map(angle) : null, eye: hasEyes ? EYE_COLUMNS.map(angle) : null });
    }
    if (rows.length === 0) throw new CaptureFormatError(`${label}: no frames`);

    let rate = options.fps ?? 0;
    if (live && options.fps === undefined) rate = CapturePerformance.inferFps(rows.map((r) => r.time));
    const useAngles = hasEyes && rows.some((r) => (r.eye ?? []).some((a) => a !== 0));
    const names = [...used.map(nameOf)];
    const eyeLook = names.map((n) => n.startsWith("eyeLook"));
    const gazeNames = ["eye_look_out_left", "eye_look_in_left", "eye_look_in_right", "eye_look_out_right", "eye_look_down_left", "eye_look_up_left", "eye_look_down_right", "eye_look_up_right"];
    const gazeStart = names.length;
    if (useAngles) names.push(...gazeNames);
    const C = names.length;
    const N = rows.length;
    const times = new Float64Array(N);
    const values = new Float32Array(N * C);
    const heads = hasHead ? new Float64Array(N * 3) : null;
    rows.forEach((r, i) => {
      const t = live ? (r.time[0] as number) * 3600 + (r.time[1] as number) * 60 + (r.time[2] as number) + (r.time[3] as number) / rate : (r.time[0] as number);
      times[i] = t;
      if (i > 0 && !(t > (times[i - 1] as number))) throw new CaptureFormatError(`${label}: line ${r.line}: time ${t} s is not after the previous line's (${times[i - 1]} s)`);
      for (let k = 0; k < r.controls.length; k++) values[i * C + k] = useAngles && eyeLook[k] ? 0 : (r.controls[k] as number);
      if (useAngles && r.eye !== null) {
        const [yl, pl, yr, pr] = r.eye as [number, number, number, number];
        const put = (name: string, a: number) => {
          values[i * C + gazeStart + gazeNames.indexOf(name)] = Math.min(1, Math.abs(a) / EYE_MAX_ANGLE);
        };
        put(yl > 0 ? "eye_look_out_left" : "eye_look_in_left", yl);
        put(yr > 0 ? "eye_look_in_right" : "eye_look_out_right", yr);
        put(pl > 0 ? "eye_look_down_left" : "eye_look_up_left", pl);
        put(pr > 0 ? "eye_look_down_right" : "eye_look_up_right", pr);
      }
      if (heads !== null && r.head !== null) heads.set(r.head, 3 * i);
    });
    const fps = live ? rate : options.fps ?? (N > 1 ? 1 / CapturePerformance.median(times) : 30);
    const headFlags = heads === null ? null : new Uint8Array(N).fill(1);
    return new CapturePerformance({ times, names, values, heads, hasHead: headFlags, fps, source: live ? "livelinkface" : "csv", unknown: unknown.map(nameOf) }, label);
  }

  /** Plain JSON frames (docs/formats.md): a list, or `{"fps", "frames"}`. */
  static fromJson(data: unknown, options: CaptureOptions = {}): CapturePerformance {
    const label = options.label ?? "capture";
    let fps = options.fps;
    let items: unknown = data;
    if (data !== null && typeof data === "object" && !Array.isArray(data)) {
      const d = data as Record<string, unknown>;
      if (d["fps"] !== undefined && fps === undefined) {
        const f = d["fps"];
        if (typeof f !== "number" || !(f > 0) || !Number.isFinite(f)) throw new CaptureFormatError(`${label}: fps: expected a positive frame rate, got ${JSON.stringify(f)}`);
        fps = f;
      }
      items = d["frames"];
      if (!Array.isArray(items)) throw new CaptureFormatError(`${label}: expected 'frames': a list of frame objects`);
    }
    if (!Array.isArray(items) || items.length === 0) throw new CaptureFormatError(`${label}: expected a non-empty list of frames`);
    const known = options.knownControls ?? (() => true);
    const frames = items.map((item, i) => {
      const where = `${label}: frames[${i}]`;
      if (item === null || typeof item !== "object" || Array.isArray(item)) throw new CaptureFormatError(`${where}: expected an object`);
      const o = item as Record<string, unknown>;
      let values: Record<string, unknown>;
      if ("controls" in o) {
        const extra = Object.keys(o).filter((k) => k !== "time" && k !== "head" && k !== "controls");
        const c = o["controls"];
        if (extra.length > 0 || c === null || typeof c !== "object" || Array.isArray(c)) throw new CaptureFormatError(`${where}: expected keys time, head, controls (an object), got ${JSON.stringify(Object.keys(o).sort())}`);
        values = c as Record<string, unknown>;
      } else {
        values = Object.fromEntries(Object.entries(o).filter(([k]) => k !== "time" && k !== "head"));
      }
      let t: number;
      if (o["time"] !== undefined) t = CapturePerformance.number(o["time"] as string, `${where}: time`);
      else if (fps !== undefined) t = i / fps;
      else throw new CaptureFormatError(`${where}: no 'time'; give every frame a time, or the file an fps`);
      const controls: Record<string, number> = {};
      for (const [n, v] of Object.entries(values)) {
        if (typeof v !== "number" || !Number.isFinite(v)) throw new CaptureFormatError(`${where}: ${n}: expected a number, got ${JSON.stringify(v)}`);
        if (v < -TOLERANCE || v > 1 + TOLERANCE) throw new CaptureFormatError(`${where}: ${n}: expected a value in [0, 1], got ${v}`);
        controls[n] = Math.min(1, Math.max(0, v));
      }
      let head: number[] | null = null;
      if (o["head"] !== undefined && o["head"] !== null) {
        const h = o["head"];
        if (!Array.isArray(h) || h.length !== 3) throw new CaptureFormatError(`${where}: head: expected [yaw, pitch, roll], got ${JSON.stringify(h)}`);
        head = h.map((x) => {
          const a = CapturePerformance.number(x as string, `${where}: head`);
          if (Math.abs(a) > Math.PI) throw new CaptureFormatError(`${where}: head: ${a} is not a head angle (|angle| > pi rad)`);
          return a;
        });
      }
      return { t, controls, head };
    });
    const all = new Set<string>();
    for (const f of frames) for (const n of Object.keys(f.controls)) all.add(n);
    const names = [...all].filter(known);
    const unknown = [...all].filter((n) => !known(n));
    const N = frames.length;
    const C = names.length;
    const times = new Float64Array(N);
    const values = new Float32Array(N * C);
    const anyHead = frames.some((f) => f.head !== null);
    const heads = anyHead ? new Float64Array(N * 3) : null;
    const hasHead = anyHead ? new Uint8Array(N) : null;
    frames.forEach((f, i) => {
      times[i] = f.t;
      if (i > 0 && !(f.t > (times[i - 1] as number))) throw new CaptureFormatError(`${label}: frames[${i}]: time ${f.t} s is not after the previous frame's (${times[i - 1]} s)`);
      names.forEach((n, k) => (values[i * C + k] = f.controls[n] ?? 0));
      if (heads !== null && hasHead !== null && f.head !== null) {
        heads.set(f.head, 3 * i);
        hasHead[i] = 1;
      }
    });
    const rate = fps ?? (N > 1 ? 1 / CapturePerformance.median(times) : 30);
    return new CapturePerformance({ times, names, values, heads, hasHead, fps: rate, source: "json", unknown }, label);
  }

  createFrame(): PerformanceFrame {
    return { controls: new Float64Array(this.controlNames.length), nS: null, nT: null, head: this.heads === null ? null : [0, 0, 0] };
  }

  sampleInto(time: number, out: PerformanceFrame): void {
    const t = this.times;
    const N = t.length;
    // binary search: the last frame at or before `time`
    let lo = 0;
    let hi = N;
    while (lo < hi) {
      const mid = (lo + hi) >> 1;
      if ((t[mid] as number) <= time) lo = mid + 1;
      else hi = mid;
    }
    const i = lo - 1;
    const C = this.controlNames.length;
    let a = i;
    let b = i;
    let w = 0;
    if (i < 0) a = b = 0;
    else if (i >= N - 1) a = b = N - 1;
    else {
      b = i + 1;
      w = (time - (t[i] as number)) / ((t[b] as number) - (t[i] as number));
    }
    for (let k = 0; k < C; k++) {
      const x = (1 - w) * (this.values[a * C + k] as number) + w * (this.values[b * C + k] as number);
      out.controls[k] = Math.min(1, Math.max(0, x));
    }
    const h = this.heads;
    const has = this.hasHead;
    if (h !== null && has !== null && out.head !== null) {
      // as Capture.at: a frame without a head takes its neighbour's
      const ia = has[a] === 1 ? a : b;
      const ib = has[b] === 1 ? b : a;
      for (let c = 0; c < 3; c++) out.head[c] = (1 - w) * (h[3 * ia + c] as number) + w * (h[3 * ib + c] as number);
    }
  }

  /** The rate of the timecodes' frame field: the first standard rate above the largest frame
   * number (a take inside one second counts as the app's default, 60). */
  static inferFps(codes: number[][]): number {
    const maxFf = Math.max(...codes.map((c) => Math.floor(c[3] as number)));
    const seconds = new Set(codes.map((c) => `${c[0]}:${c[1]}:${c[2]}`));
    for (const rate of STANDARD_FPS) if (rate > maxFf && (seconds.size > 1 || rate >= 60)) return rate;
    if (maxFf < 60) return 60;
    throw new CaptureFormatError(`cannot infer the frame rate from timecode frame numbers up to ${maxFf}`);
  }

  private static median(times: Float64Array): number {
    const d = Array.from(times.subarray(1), (x, i) => x - (times[i] as number)).sort((p, q) => p - q);
    const m = d.length >> 1;
    return d.length % 2 ? (d[m] as number) : ((d[m - 1] as number) + (d[m] as number)) / 2;
  }

  private static cells(line: string): string[] {
    return line.split(",").map((c) => c.trim());
  }

  private static number(text: string | undefined, where: string): number {
    const x = text === undefined || text === "" ? NaN : Number(text);
    if (!Number.isFinite(x)) throw new CaptureFormatError(`${where}: expected a finite number, got ${JSON.stringify(text)}`);
    return x;
  }
}
