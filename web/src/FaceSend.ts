import { FaceTracker } from "./FaceTracker";
import { LiveLink } from "./LiveLink";
import { LiveSender } from "./LiveSender";
import { OneEuro } from "./OneEuro";
import type { Viewer } from "./Viewer";

/**
 * "Send my face" (`?track=1`, docs/viewer.md): the webcam (getUserMedia) tracked in the page
 * (`FaceTracker`: MediaPipe's face landmarker), the points turned into controls and a head pose
 * by a solver (`TrackSolver`: shiwa's expression solver in TypeScript), smoothed (One-Euro),
 * shown on the viewer's face and, with a room's sender token (`&room=R&token=SENDER_TOKEN`),
 * sent to the room as its stream (`LiveSender`, with the head).
 *
 * Each new camera frame (`requestVideoFrameCallback`) is tracked once; the face is drawn once
 * per tracked frame. `window.shiwa.track` exposes the state to scripts and the browser tests.
 */

/** What the page needs of a solver: the control names it sets, and one solve per frame. */
export interface TrackSolver {
  readonly names: readonly string[];
  /** from the 468 points, or 478 with the irises (pixels, `FaceTracker.current()`), of an
   * image `width` x `height`, writes `out` (no allocation) */
  solveInto(points: Float64Array, width: number, height: number, out: TrackSolution): void;
  reset(): void;
  /** take the person's rest shape from frames of their resting face (each as `points`) */
  calibrate(samples: readonly Float64Array[], width: number, height: number): void;
  /** after `calibrate`: the tracker's change of that shape as the head turns, from frames of
   * the resting face turning slowly (throws where it turned too little) */
  calibrateTurns?(samples: readonly Float64Array[], width: number, height: number): TurnReading;
  /** the turn calibration in force (null before one, or after a new `calibrate`) */
  readonly turns?: TurnReading | null;
}

/** What a turn calibration took: its frames, the rms offset from the rest shape before and
 * after the correction (metres), and (where the solver says) the (yaw, pitch, roll) range it
 * covered, radians. */
export interface TurnReading {
  frames: number;
  rms: [number, number];
  low?: ArrayLike<number>;
  high?: ArrayLike<number>;
}

export interface TrackSolution {
  /** aligned with the solver's `names`, in [0, 1] */
  controls: Float64Array;
  /** yaw, pitch, roll radians */
  head: Float64Array;
  /** in [0, 1]; 0 when the points could not be solved */
  confidence: number;
  residual: number;
}

export interface FaceSendOptions {
  /** the camera's requested size, pixels */
  width?: number;
  height?: number;
  /** One-Euro settings for the controls and the head */
  face?: { minCutoff: number; beta: number };
  head?: { minCutoff: number; beta: number };
  /** show the reading on the page's own face (false: track and send only, for a computer
   * whose drawing is slow: software WebGL) */
  showFace?: boolean;
  /** solutions below this confidence leave the face as it was (an uncalibrated face other
   * than the canonical one reads about 0.15: its rest shape counts as misfit) */
  minConfidence?: number;
}

export const FACE_SEND_DEFAULTS: Required<FaceSendOptions> = {
  width: 640, height: 480, showFace: true, face: { minCutoff: 3.0, beta: 1.0 }, head: { minCutoff: 1.5, beta: 0.5 }, minConfidence: 0.05,
};

export type FaceSendState = "loading" | "camera" | "tracking" | "no face" | "failed";

export interface FaceSendHook {
  state(): FaceSendState;
  text(): string;
  error(): string | null;
  stats(): Record<string, number>;
  /** the last found points (468 x 3, pixels) as a plain array, or null */
  landmarks(): number[] | null;
  /** the last solution's controls by name (smoothed), {} without a solver */
  controls(): Record<string, number>;
  head(): number[];
  sending(on: boolean): void;
  /** one tracked frame's points and reading together: {frame, points (468 x 3), irises (the
   * 10 iris points after them, the subject's right first, or null), controls} or null */
  sample(): { frame: number; points: number[]; irises: number[] | null; controls: Record<string, number> } | null;
  /** take the next `seconds` of tracked frames as the person's resting face */
  calibrate(seconds?: number): Promise<number>;
  /** take the next `seconds` of tracked frames as the resting face turning (after `calibrate`) */
  calibrateTurns(seconds?: number): Promise<number>;
  /** the turn calibration in force: its frames and the yaw and pitch it spanned (degrees), or null */
  turns(): { frames: number; yawDeg: number; pitchDeg: number } | null;
}

const FPS_WINDOW = 1000;

export class FaceSend {
  readonly options: Required<FaceSendOptions>;
  state: FaceSendState = "loading";
  error: string | null = null;
  tracker: FaceTracker | null = null;
  sender: LiveSender | null = null;
  readonly video: HTMLVideoElement;
  private readonly overlay: HTMLCanvasElement | null;
  private solution: TrackSolution | null = null;
  /** the solution's controls after the One-Euro filter: what is shown and sent */
  private smoothed = new Float64Array(0);
  private faceFilter = new OneEuro(0);
  private readonly headFilter: OneEuro;
  private readonly head = new Float64Array(3);
  private readonly viewerHead: [number, number, number] = [0, 0, 0];
  private controlIndex = new Int32Array(0);
  private lastTime = -1;
  private hasPoints = false;
  private readonly stats = { frames: 0, found: 0, irises: 0, solved: 0, fps: 0, detectMs: 0, solveMs: 0, sent: 0, width: 0, height: 0 };
  private fpsCount = 0;
  private fpsStart = -1;
  /** frames being gathered for `calibrate` (only while it runs), and when it ends */
  private resting: Float64Array[] | null = null;
  private restingUntil = 0;
  private restingTurns = false;
  private restingDone: ((n: number) => void) | null = null;
  private restingFailed: ((e: Error) => void) | null = null;

  constructor(private readonly viewer: Viewer, private solver: TrackSolver | null, options: FaceSendOptions = {}, showPreview = true) {
    this.options = { ...FACE_SEND_DEFAULTS, ...options };
    this.headFilter = new OneEuro(3, this.options.head);
    this.video = document.createElement("video");
    this.video.muted = true;
    this.video.playsInline = true;
    this.video.id = "camera";
    const box = "position:absolute;right:8px;top:8px;width:200px;transform:scaleX(-1);border-radius:4px;";
    this.video.style.cssText = box;
    this.overlay = showPreview ? document.createElement("canvas") : null;
    if (this.overlay !== null) {
      this.overlay.style.cssText = `${box}pointer-events:none;`;
      document.body.append(this.video, this.overlay);
    } else {
      this.video.style.display = "none";
      document.body.append(this.video);
    }
    if (solver !== null) this.setSolver(solver);
  }

  /** Use `solver` (its names mapped onto the viewer's controls; names the rig lacks are
   * solved and sent, not shown). */
  setSolver(solver: TrackSolver): void {
    this.solver = solver;
    const n = solver.names.length;
    this.solution = { controls: new Float64Array(n), head: new Float64Array(3), confidence: 0, residual: 0 };
    this.smoothed = new Float64Array(n);
    this.faceFilter = new OneEuro(n, this.options.face);
    const map = this.viewer.driver?.controlMap;
    this.controlIndex = Int32Array.from(solver.names, (name) => map?.indexOf(name) ?? -1);
  }

  /** Send the solved face into the room at `url` (a sender token's WebSocket URL). */
  sendTo(url: string): LiveSender | null {
    if (this.solver === null) return null;
    this.sender = new LiveSender(url, this.solver.names, { head: true });
    this.sender.start();
    return this.sender;
  }

  /** Load the tracker, open the camera, and track every new frame. */
  async start(): Promise<void> {
    try {
      this.tracker = await FaceTracker.create();
      this.state = "camera";
      if (navigator.mediaDevices?.getUserMedia === undefined) throw new Error("expected a browser with camera access (navigator.mediaDevices.getUserMedia), got none: open the page over http://localhost or https");
      const stream = await navigator.mediaDevices.getUserMedia({ video: { width: this.options.width, height: this.options.height }, audio: false }).catch((e: unknown) => {
        const why = e instanceof Error ? `${e.name}: ${e.message}` : String(e);
        throw new Error(`expected the camera, got ${why} (allow the camera for this page, or plug one in)`);
      });
      this.video.srcObject = stream;
      await this.video.play();
      this.state = "no face";
      this.schedule();
    } catch (e) {
      this.state = "failed";
      this.error = e instanceof Error ? e.message : String(e);
      throw e;
    }
  }

  private schedule(): void {
    const v = this.video as HTMLVideoElement & { requestVideoFrameCallback?: (cb: (now: number) => void) => number };
    if (typeof v.requestVideoFrameCallback === "function") v.requestVideoFrameCallback((now) => this.frame(now));
    else requestAnimationFrame((now) => this.frame(now));
  }

  /** One camera frame: track, solve, smooth, show, send. */
  private frame(now: number): void {
    const tracker = this.tracker;
    if (tracker === null) return;
    const v = this.video;
    const found = tracker.detect(v, now);
    this.stats.frames++;
    this.stats.detectMs += (tracker.lastMs - this.stats.detectMs) / 8;
    this.stats.width = v.videoWidth;
    this.stats.height = v.videoHeight;
    this.countFps(now);
    this.hasPoints = found;
    this.state = found ? "tracking" : "no face";
    if (found) {
      this.stats.found++;
      if (tracker.hasIris) this.stats.irises++;
      const points = tracker.current(); // with the irises when found: the gaze
      if (this.resting !== null) this.rest(points, now);
      this.solve(points, v.videoWidth, v.videoHeight, now);
    } else {
      // a lost face: the next reading starts afresh (no smoothing toward where it left)
      this.solver?.reset();
      this.faceFilter.reset();
      this.headFilter.reset();
      this.lastTime = -1;
    }
    this.drawPoints(found ? tracker.current() : null);
    this.schedule();
  }

  /** Gather the resting face's frames; at the end, calibrate the solver on them. */
  calibrate(seconds = 1): Promise<number> {
    return this.gather(seconds, false);
  }

  /** Gather frames of the resting face while the head turns slowly (left and right, up and
   * down); at the end, the solver's turn calibration (`ExpressionSolver.calibrateTurns`). */
  calibrateTurns(seconds = 6): Promise<number> {
    return this.gather(seconds, true);
  }

  private gather(seconds: number, turns: boolean): Promise<number> {
    const what = turns ? "calibrateTurns" : "calibrate";
    return new Promise((resolve, reject) => {
      if (this.solver === null) {
        reject(new Error(`${what}: expected a solver, got none (the basis did not load)`));
        return;
      }
      if (turns && this.solver.calibrateTurns === undefined) {
        reject(new Error("calibrateTurns: expected a solver with a turn calibration, got one without"));
        return;
      }
      if (!(Number.isFinite(seconds) && seconds > 0)) {
        reject(new RangeError(`${what}: expected seconds > 0, got ${seconds}`));
        return;
      }
      this.resting = [];
      this.restingUntil = performance.now() + 1000 * seconds;
      this.restingTurns = turns;
      this.restingDone = resolve;
      this.restingFailed = reject;
    });
  }

  private rest(points: Float64Array, now: number): void {
    const frames = this.resting;
    if (frames === null) return;
    frames.push(points.slice());
    if (now < this.restingUntil) return;
    this.resting = null;
    const done = this.restingDone;
    const failed = this.restingFailed;
    this.restingDone = null;
    this.restingFailed = null;
    try {
      if (this.restingTurns) this.solver?.calibrateTurns?.(frames, this.video.videoWidth, this.video.videoHeight);
      else this.solver?.calibrate(frames, this.video.videoWidth, this.video.videoHeight);
    } catch (e: unknown) {
      failed?.(e instanceof Error ? e : new Error(String(e)));
      return;
    }
    done?.(frames.length);
  }

  private solve(points: Float64Array, width: number, height: number, now: number): void {
    const solver = this.solver;
    const s = this.solution;
    if (solver === null || s === null) return;
    const t0 = performance.now();
    solver.solveInto(points, width, height, s);
    this.stats.solveMs += (performance.now() - t0 - this.stats.solveMs) / 8;
    if (!(s.confidence >= this.options.minConfidence)) return;
    this.stats.solved++;
    const dt = this.lastTime < 0 ? 0 : (now - this.lastTime) / 1000;
    this.lastTime = now;
    const shown = this.smoothed;
    shown.set(s.controls);
    this.faceFilter.filter(shown, dt);
    for (let k = 0; k < 3; k++) this.head[k] = s.head[k] as number;
    this.headFilter.filter(this.head, dt);
    if (this.options.showFace) this.show(shown);
    if (this.sender?.send(shown, this.head, Date.now())) this.stats.sent = this.sender.sent;
  }

  /** The reading onto the viewer's face (drawn at its next animation frame). */
  private show(values: Float64Array): void {
    const viewer = this.viewer;
    if (viewer.performance !== null) viewer.stop();
    for (let k = 0; k < this.controlIndex.length; k++) {
      const i = this.controlIndex[k] as number;
      if (i >= 0) viewer.controls[i] = values[k] as number;
    }
    for (let k = 0; k < 3; k++) this.viewerHead[k] = this.head[k] as number;
    viewer.frame.head = this.viewerHead;
    viewer.invalidate();
  }

  private countFps(now: number): void {
    if (this.fpsStart < 0) this.fpsStart = now;
    this.fpsCount++;
    if (now - this.fpsStart >= FPS_WINDOW) {
      this.stats.fps = (this.fpsCount * 1000) / (now - this.fpsStart);
      this.fpsStart = now;
      this.fpsCount = 0;
    }
  }

  /** The camera picture's found points as dots over the preview. */
  private drawPoints(points: Float64Array | null): void {
    const c = this.overlay;
    if (c === null) return;
    const w = this.video.videoWidth;
    const h = this.video.videoHeight;
    if (c.width !== w || c.height !== h) {
      c.width = w;
      c.height = h;
    }
    const g = c.getContext("2d");
    if (g === null) return;
    g.clearRect(0, 0, w, h);
    if (points === null) return;
    g.fillStyle = "#7fd0ff";
    const r = Math.max(1, w / 320);
    for (let i = 0; i < points.length; i += 3) g.fillRect((points[i] as number) - r / 2, (points[i + 1] as number) - r / 2, r, r);
  }

  /** One line for the status overlay. */
  describe(): string {
    if (this.state === "failed") return `send my face: ${this.error ?? "failed"}`;
    if (this.state === "loading") return "send my face: loading the face model…";
    if (this.state === "camera") return "send my face: waiting for the camera…";
    const st = this.stats;
    const solver = this.solver === null ? " · no solver" : "";
    const sending = this.sender === null ? "" : ` · room ${this.sender.state}${this.sender.refusal !== null ? ` (${this.sender.refusal})` : ""}, ${st.sent} sent`;
    const gaze = this.tracker?.irisNote != null ? " · no gaze (no iris model)" : "";
    const turns = this.turns() !== null ? " · turns calibrated" : "";
    return `${this.state === "tracking" ? "tracking" : "no face found"} · ${st.fps.toFixed(1)} fps · landmarks ${st.detectMs.toFixed(0)} ms${gaze}${solver}${turns}${sending}`;
  }

  /** The solver's turn calibration in force, its spans in degrees (NaN where the solver gives
   * no range); null without one (a new resting face ends the one made on the old). */
  turns(): { frames: number; yawDeg: number; pitchDeg: number } | null {
    const t = this.solver?.turns ?? null;
    if (t === null) return null;
    const span = (a: number) => (t.low !== undefined && t.high !== undefined ? (((t.high[a] as number) - (t.low[a] as number)) * 180) / Math.PI : NaN);
    return { frames: t.frames, yawDeg: span(0), pitchDeg: span(1) };
  }

  hook(): FaceSendHook {
    return {
      state: () => this.state,
      text: () => this.describe(),
      error: () => this.error,
      stats: () => ({ ...this.stats, detections: this.tracker?.detections ?? 0 }),
      landmarks: () => (this.hasPoints && this.tracker !== null ? Array.from(this.tracker.points) : null),
      controls: () => {
        const out: Record<string, number> = {};
        this.solver?.names.forEach((n, i) => (out[n] = (this.smoothed[i] as number | undefined) ?? 0));
        return out;
      },
      head: () => Array.from(this.head),
      sample: () => {
        if (!this.hasPoints || this.tracker === null) return null;
        const controls: Record<string, number> = {};
        this.solver?.names.forEach((n, i) => (controls[n] = (this.smoothed[i] as number | undefined) ?? 0));
        const t = this.tracker;
        const irises = t.hasIris ? Array.from(t.withIris.subarray(t.points.length)) : null;
        return { frame: this.stats.frames, points: Array.from(t.points), irises, controls };
      },
      calibrate: (seconds) => this.calibrate(seconds),
      calibrateTurns: (seconds) => this.calibrateTurns(seconds),
      turns: () => this.turns(),
      sending: (on) => {
        if (this.sender === null) return;
        if (on) this.sender.start();
        else this.sender.stop();
      },
    };
  }

  /** The page's `?track=1` mode: start, and send into `?room=R&token=T` when T is its
   * sender token. Returns the hook for `window.shiwa.track`. */
  static run(viewer: Viewer, params: URLSearchParams, say: (text: string) => void, solver: TrackSolver | null): FaceSendHook {
    // ?face=0: track and send without redrawing the page's own face
    const show = params.get("overlay") !== "0";
    const send = new FaceSend(viewer, solver, { showFace: params.get("face") !== "0" }, show);
    const room = params.get("room");
    const token = params.get("token");
    if (room !== null && token !== null) {
      if (!token.startsWith("v1.s.")) say("send my face: the token is not the room's sender token (shiwa room create prints both)");
      else if (solver === null) say("send my face: no solver, so nothing is sent to the room");
      else send.sendTo(LiveLink.roomUrl(location, room, token));
    }
    const status = document.createElement("div");
    status.id = "track";
    status.style.cssText = "position:absolute;right:8px;bottom:8px;padding:4px 8px;background:rgba(0,0,0,.55);border-radius:4px;font-variant-numeric:tabular-nums;";
    const line = document.createElement("span");
    const rest = document.createElement("button");
    rest.textContent = "calibrate: my resting face (1 s)";
    rest.style.marginLeft = "8px";
    rest.addEventListener("click", () => {
      rest.disabled = true;
      send.calibrate(1).then((n) => say(`send my face: calibrated on ${n} frames of the resting face`), (e: unknown) => say(e instanceof Error ? e.message : String(e))).finally(() => (rest.disabled = false));
    });
    const turn = document.createElement("button");
    turn.textContent = "then: turn my head slowly (6 s)";
    turn.style.marginLeft = "8px";
    turn.addEventListener("click", () => {
      turn.disabled = true;
      say("send my face: turn your head slowly left and right, up and down, keeping your face at rest");
      send.calibrateTurns(6).then(
        (n) => {
          const t = send.turns();
          const spans = t !== null && Number.isFinite(t.yawDeg) ? ` (yaw ${t.yawDeg.toFixed(0)}°, pitch ${t.pitchDeg.toFixed(0)}°)` : "";
          say(`send my face: turn calibration from ${n} frames${spans}`);
        },
        (e: unknown) => say(e instanceof Error ? e.message : String(e)),
      ).finally(() => (turn.disabled = false));
    });
    status.append(line, rest, turn);
    if (show) document.body.appendChild(status);
    setInterval(() => (line.textContent = send.describe()), 250);
    send.start().catch((e: unknown) => say(e instanceof Error ? e.message : String(e)));
    return send.hook();
  }
}
