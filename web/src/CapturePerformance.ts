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
 * Between frames the values are interpolated linearly; outside, the first / last frame holds.
 */
export class CapturePerformance implements Performance {
  readonly label: string;
  readonly duration: number;
  readonly fps: number;
  readonly times: Float64Array;
  readonly controlNames: readonly string[];
  readonly unknownNames: readonly string[];
  /** (N, C) values per frame for controlNames */
  private readonly values: Float64Array;
  /** (N, 3) head angles, or null */
  private readonly heads: Float64Array | null;
  readonly source: "livelinkface" | "csv";

  constructor(text: string, options: CaptureOptions = {}) {
    this.label = options.label ?? "capture";
    const lines = text.replace(/^\uFEFF/, "").split(/\r?\n/);
    const header = CapturePerformance.cells(lines[0] ?? "");
    if (header.length === 0 || (header.length === 1 && header[0] === "")) throw new CaptureFormatError(`${this.label}: empty file`);
    const dup = header.filter((h, i) => header.indexOf(h) !== i);
    if (dup.length > 0) throw new CaptureFormatError(`${this.label}: line 1: duplicate columns ${JSON.stringify([...new Set(dup)])}`);
    const col = new Map(header.map((h, i) => [h, i]));
    const live = col.has("Timecode");
    this.source = live ? "livelinkface" : "csv";
    if (!live && !col.has("time") && options.fps === undefined) {
      throw new CaptureFormatError(`${this.label}: line 1: expected a 'Timecode' (Live Link Face) or 'time' column, got ${JSON.stringify(header.slice(0, 4))}...`);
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
      const where = `${this.label}: line ${li + 1}`;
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
    if (rows.length === 0) throw new CaptureFormatError(`${this.label}: no frames`);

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
    const values = new Float64Array(N * C);
    const heads = hasHead ? new Float64Array(N * 3) : null;
    rows.forEach((r, i) => {
      const t = live ? (r.time[0] as number) * 3600 + (r.time[1] as number) * 60 + (r.time[2] as number) + (r.time[3] as number) / rate : (r.time[0] as number);
      times[i] = t;
      if (i > 0 && !(t > (times[i - 1] as number))) throw new CaptureFormatError(`${this.label}: line ${r.line}: time ${t} s is not after the previous line's (${times[i - 1]} s)`);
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
    const t0 = times[0] as number;
    for (let i = 0; i < N; i++) times[i] = (times[i] as number) - t0;
    this.times = times;
    this.values = values;
    this.heads = heads;
    this.controlNames = names;
    this.unknownNames = unknown.map(nameOf);
    this.duration = times[N - 1] as number;
    this.fps = live ? rate : options.fps ?? (N > 1 ? 1 / CapturePerformance.median(times) : 30);
  }

  createFrame(): PerformanceFrame {
    return { controls: Object.fromEntries(this.controlNames.map((n) => [n, 0])), nS: null, nT: null, head: this.heads === null ? null : [0, 0, 0] };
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
      out.controls[this.controlNames[k] as string] = Math.min(1, Math.max(0, x));
    }
    const h = this.heads;
    if (h !== null && out.head !== null) {
      for (let c = 0; c < 3; c++) out.head[c] = (1 - w) * (h[3 * a + c] as number) + w * (h[3 * b + c] as number);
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
