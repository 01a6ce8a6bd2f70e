import { BoxLeastSquares } from "./BoxLeastSquares";
import type { TrackSolution, TrackSolver } from "./FaceSend";
import { SimilarityFit } from "./SimilarityFit";
import { N_MESH, type SolverBasis } from "./SolverBasis";

/**
 * Tracked points -> ARKit controls and head pose: the twin of `shiwa.track.solver.
 * ExpressionSolver` (the same steps, held to Python's answers by the unit tests):
 *
 * 1. the head pose (as `shiwa.track.pose.pose_face`): a robust similarity from the rest points
 *    onto the tracked ones (`SimilarityFit`, weighted by the basis's `pose_weights`), then the
 *    camera's perspective undone (a pinhole of `fovY` degrees magnifies the nearer points; each
 *    point's depth from the posed rest shape plus the last frame's expression) and the pose
 *    refitted, twice;
 * 2. the points brought back into the rig frame, minus the rest points: the expression's
 *    displacement `r`, in face sizes;
 * 3. the controls by bounded least squares (`BoxLeastSquares`):
 *    `min 1/2 |B(j) c - r|²_W + Σ h_k (smoothness/2 (c_k - c_prev_k)² + sparsity c_k)`,
 *    `0 ≤ c ≤ 1`, with `B(j) = (1 - j) D + j D_open` for the jaw opening `j`, blended again at
 *    the new opening and solved once more where the solve moved it by more than 0.02.
 *
 * With the 10 iris points (478 points), the gaze as Python reads it: each iris centre's offset
 * from its rest place over the eye's radius (times `gaze_gains`), read as the eye's turn, gives
 * the `eyeLook*` controls (an eye shut in the last frame keeps its gaze), and the lids' follow
 * of that gaze is taken off the data. The page's tracker gives the irises from the iris model
 * (`FaceTracker.current()`); with the 468 mesh points alone the gaze controls stay 0 (as
 * Python's solver leaves them).
 */

export interface ExpressionSolverOptions {
  /** weight of the previous frame's values against this frame's data (>= 0) */
  smoothness?: number;
  /** pull of each control toward 0 (>= 0) */
  sparsity?: number;
  /** the camera's vertical field of view, degrees, for undoing the perspective (0: weak
   * perspective, no undoing) */
  fovY?: number;
}

/** `fovY` as Python's `shiwa.track.pose.DEFAULT_FOV_Y` (shiwa's render camera) */
export const EXPRESSION_SOLVER_DEFAULTS: Required<ExpressionSolverOptions> = { smoothness: 0.1, sparsity: 0.002, fovY: 20 };

/** the tracker's point noise the pose fit expects at least, in face sizes */
export const POSE_NOISE = 0.004;
/** residual (face sizes) at which the confidence has halved on account of the misfit */
export const RESIDUAL_SCALE = 0.02;
/** the jaw opening a solve may move before the system is blended again and re-solved */
export const RELINEARISE_STEP = 0.02;
/** rounds of undoing the perspective and refitting the pose */
export const PERSPECTIVE_ROUNDS = 2;
/** reweighting rounds of a pose fit started from the last frame's (`shiwa.track.pose.WARM_ITERATIONS`) */
export const WARM_ITERATIONS = 1;
/** rounds of undoing the perspective after a pose fit started from the last frame's */
export const WARM_PERSPECTIVE_ROUNDS = 1;
/** a pose fit started from the last frame's that keeps less of the prior weight is done again from the prior */
export const WARM_MIN_INLIERS = 0.5;
/** above this eyeBlink the iris is hidden by the lid: that eye's gaze keeps its last value */
export const BLINK_HOLDS_GAZE = 0.5;
/** gaze values below this read as 0, above twice this as they are, a ramp between */
export const GAZE_DEADBAND = 0.06;
/** the least span of yaw and of pitch (degrees) a turn calibration must cover
 * (`shiwa.track.turns.MIN_TURN_DEG`) */
export const MIN_TURN_DEG = 6;
/** the turn calibration's ridge weight, relative to the mean of its terms' squares */
export const TURN_RIDGE = 1e-3;
/** the turn calibration's terms: yaw, pitch, roll, their squares and their products */
export const TURN_TERMS = 9;

/** What `calibrateTurns` measured (as `shiwa.track.turns.TurnCorrection`). */
export interface TurnCalibration {
  frames: number;
  /** the calibration frames' rms offset from the rest shape before and after the correction, metres */
  rms: [number, number];
  /** the (yaw, pitch, roll) range covered, radians; angles outside it are clipped to it */
  low: Float64Array;
  high: Float64Array;
}

function turnTerms(a: ArrayLike<number>, out: Float64Array): void {
  const y = a[0] as number;
  const p = a[1] as number;
  const r = a[2] as number;
  out[0] = y; out[1] = p; out[2] = r; out[3] = y * y; out[4] = p * p; out[5] = r * r; out[6] = y * p; out[7] = y * r; out[8] = p * r;
}

/** Solve `a x = b` for symmetric positive definite `a` (n x n, row-major) and `m` right-hand
 * sides (`b` n x m, row-major), by Cholesky; returns x (n x m). */
function solveSpd(a: Float64Array, b: Float64Array, n: number, m: number): Float64Array {
  const l = new Float64Array(n * n);
  for (let i = 0; i < n; i++) {
    for (let j = 0; j <= i; j++) {
      let s = a[i * n + j] as number;
      for (let k = 0; k < j; k++) s -= (l[i * n + k] as number) * (l[j * n + k] as number);
      l[i * n + j] = i === j ? Math.sqrt(Math.max(s, 1e-300)) : s / (l[j * n + j] as number);
    }
  }
  const x = b.slice();
  for (let c = 0; c < m; c++) {
    for (let i = 0; i < n; i++) {
      let s = x[i * m + c] as number;
      for (let k = 0; k < i; k++) s -= (l[i * n + k] as number) * (x[k * m + c] as number);
      x[i * m + c] = s / (l[i * n + i] as number);
    }
    for (let i = n - 1; i >= 0; i--) {
      let s = x[i * m + c] as number;
      for (let k = i + 1; k < n; k++) s -= (l[k * n + i] as number) * (x[k * m + c] as number);
      x[i * m + c] = s / (l[i * n + i] as number);
    }
  }
  return x;
}

/** points with the irises: the mesh's 468, then 5 per iris (the subject's right first) */
export const N_WITH_IRIS = 478;
const PI = N_WITH_IRIS * 3;

function deadband(v: number): number {
  const d = GAZE_DEADBAND;
  return v <= d ? 0 : v < 2 * d ? 2 * (v - d) : v;
}

const P = N_MESH * 3;

export class ExpressionSolver implements TrackSolver {
  readonly options: Required<ExpressionSolverOptions>;
  /** the solved controls, then the gaze controls (all the basis names) */
  readonly names: readonly string[];
  private readonly k: number;
  private readonly w: Float64Array;
  private readonly d0: Float64Array;
  private readonly d1: Float64Array;
  private readonly h00: Float64Array;
  private readonly h01: Float64Array;
  private readonly h11: Float64Array;
  private readonly hScale: Float64Array;
  private readonly jaw: number;
  private readonly floor: number;
  private neutral: Float64Array;
  private readonly fit = new SimilarityFit(N_MESH);
  private readonly box: BoxLeastSquares;
  private readonly seen = new Float64Array(PI);
  private readonly cam = new Float64Array(PI);
  private readonly q = new Float64Array(PI);
  private readonly r = new Float64Array(P);
  private readonly g0: Float64Array;
  private readonly g1: Float64Array;
  /** the data term at the solved jaw opening (h, g) and the system solved (with the priors) */
  private readonly h: Float64Array;
  private readonly g: Float64Array;
  private readonly hp: Float64Array;
  private readonly gp: Float64Array;
  private readonly c: Float64Array;
  private readonly prev: Float64Array;
  private hasPrev = false;
  /** the last frame's expression (468, 3) metres, for the points' depths */
  private readonly prevModel = new Float64Array(P);
  private hasPrevModel = false;
  /** whether `fit` holds the last solved frame's pose (the next frame's fit starts from it) */
  private hasPrevFit = false;
  private readonly model = new Float64Array(PI);
  /** gaze: the lids' follow per gaze control (8, 468*3) in face sizes, and its products */
  private readonly gz: Float64Array;
  private readonly gwg: Float64Array;
  private readonly dg0: Float64Array;
  private readonly dg1: Float64Array;
  private readonly gaze: Float64Array;
  private readonly regaze: Float64Array;
  private readonly prevGaze: Float64Array;
  private readonly g0r: Float64Array;
  private readonly g1r: Float64Array;
  private readonly prevBlink = new Float64Array(2);
  private readonly blinkNow = new Float64Array(2);
  private readonly blinkIndex: readonly [number, number];
  private readonly gazeIndex: Int32Array;
  /** the irises' rest offsets from the eye centres (right x, y, left x, y), metres */
  private readonly irisRest = new Float64Array(4);
  private readonly offsets = new Float64Array(4);
  private readonly centroid = new Float64Array(3);
  /** the rest head rotation (calibrate), row-major; head angles are read relative to it */
  private readonly restRotation = Float64Array.from([1, 0, 0, 0, 1, 0, 0, 0, 1]);
  private readonly relative = new Float64Array(9);
  private readonly turned = new SimilarityFit(N_MESH);
  /** the turn calibration (`calibrateTurns`): TURN_TERMS x m coefficients over the first m/3
   * points, the calibrated angle range, what was measured */
  private turnCoef: Float64Array | null = null;
  private turnInfo: TurnCalibration | null = null;
  private readonly angles = new Float64Array(3);
  private readonly terms = new Float64Array(TURN_TERMS);
  private wsum = 0;
  private jawNow = 0;

  constructor(readonly basis: SolverBasis, options: ExpressionSolverOptions = {}) {
    this.options = { ...EXPRESSION_SOLVER_DEFAULTS, ...options };
    for (const [name, v] of Object.entries(this.options)) {
      if (!(Number.isFinite(v) && v >= 0)) throw new RangeError(`${name}: expected a finite number >= 0, got ${v}`);
    }
    const k = basis.controls.length;
    this.k = k;
    this.names = [...basis.controls, ...basis.gazeControls];
    const size = basis.faceSize;
    this.w = basis.pointWeights;
    this.d0 = basis.displacements.map((x) => x / size);
    this.d1 = basis.openDisplacements.map((x) => x / size);
    const gram = (a: Float64Array, b: Float64Array) => {
      const out = new Float64Array(k * k);
      for (let i = 0; i < k; i++) {
        for (let j = 0; j < k; j++) {
          let s = 0;
          for (let p = 0; p < P; p++) s += (a[i * P + p] as number) * (this.w[p] as number) * (b[j * P + p] as number);
          out[i * k + j] = s;
        }
      }
      return out;
    };
    this.h00 = gram(this.d0, this.d0);
    const h01 = gram(this.d0, this.d1);
    this.h01 = new Float64Array(k * k);
    for (let i = 0; i < k; i++) for (let j = 0; j < k; j++) this.h01[i * k + j] = (h01[i * k + j] as number) + (h01[j * k + i] as number);
    this.h11 = gram(this.d1, this.d1);
    this.hScale = new Float64Array(k);
    for (let i = 0; i < k; i++) this.hScale[i] = Math.max(this.h00[i * k + i] as number, 1e-12);
    this.jaw = basis.controls.indexOf("jawOpen");
    this.floor = POSE_NOISE * size;
    this.neutral = basis.neutral.slice();
    this.box = new BoxLeastSquares(k);
    this.g0 = new Float64Array(k);
    this.g1 = new Float64Array(k);
    this.h = new Float64Array(k * k);
    this.g = new Float64Array(k);
    this.hp = new Float64Array(k * k);
    this.gp = new Float64Array(k);
    const ng = basis.gazeControls.length;
    this.gz = basis.gazeDisplacements.map((x) => x / size);
    this.gwg = new Float64Array(ng * ng);
    for (let a = 0; a < ng; a++) for (let b = 0; b < ng; b++) {
      let sum = 0;
      for (let p = 0; p < P; p++) sum += (this.gz[a * P + p] as number) * (this.w[p] as number) * (this.gz[b * P + p] as number);
      this.gwg[a * ng + b] = sum;
    }
    const cross = (d: Float64Array) => {
      const out = new Float64Array(k * ng);
      for (let i = 0; i < k; i++) for (let m = 0; m < ng; m++) {
        let sum = 0;
        for (let p = 0; p < P; p++) sum += (d[i * P + p] as number) * (this.w[p] as number) * (this.gz[m * P + p] as number);
        out[i * ng + m] = sum;
      }
      return out;
    };
    this.dg0 = cross(this.d0);
    this.dg1 = cross(this.d1);
    this.gaze = new Float64Array(ng);
    this.regaze = new Float64Array(ng);
    this.prevGaze = new Float64Array(ng);
    this.g0r = new Float64Array(k);
    this.g1r = new Float64Array(k);
    this.blinkIndex = [basis.controls.indexOf("eyeBlinkRight"), basis.controls.indexOf("eyeBlinkLeft")];
    const dirs = ["Out", "In", "Up", "Down"];
    this.gazeIndex = Int32Array.from(["Right", "Left"].flatMap((side) => dirs.map((d) => basis.gazeControls.indexOf(`eyeLook${d}${side}`))));
    for (let p = 0; p < P; p++) this.wsum += this.w[p] as number;

    this.c = new Float64Array(k);
    this.prev = new Float64Array(k);
  }

  /** Forget the previous frame (after a lost face): no smoothness toward it. */
  reset(): void {
    this.hasPrev = false;
    this.hasPrevModel = false;
    this.hasPrevFit = false;
    this.prevGaze.fill(0);
    this.prevBlink.fill(0);
  }

  /** The person's rest shape from frames of their resting face looking at the camera (each
   * (468, 3) pixels of a `width` x `height` image): each posed onto the current rest shape and
   * brought into the rig frame, twice; the rest shape becomes their per-coordinate median, and
   * their mean head rotation the zero of the head angles. */
  calibrate(samples: readonly Float64Array[], width: number, height: number): void {
    if (samples.length === 0) throw new RangeError("calibrate: expected at least one sample of 468 points, got none");
    for (const s of samples) if (s.length !== P && s.length !== PI) throw new RangeError(`calibrate: expected samples of ${P} or ${PI} numbers (468 or 478 points), got ${s.length}`);
    this.turnCoef = null; // measured from the old rest shape
    this.turnInfo = null;
    this.reset();
    const rigPoints = samples.map((s) => new Float64Array(s.length));
    const rotations = samples.map(() => new Float64Array(9));
    const column = new Float64Array(samples.length);
    let template = this.basis.neutral;
    for (let pass = 0; pass < 2; pass++) {
      samples.forEach((s, i) => {
        this.posed(s, width, height, template, rigPoints[i] as Float64Array, i > 0); // each from the one before
        (rotations[i] as Float64Array).set(this.fit.rotation);
      });
      const next = new Float64Array(P);
      for (let p = 0; p < P; p++) {
        for (let i = 0; i < samples.length; i++) column[i] = (rigPoints[i] as Float64Array)[p] as number;
        const sorted = column.slice().sort();
        const m = sorted.length >> 1;
        next[p] = sorted.length % 2 === 1 ? (sorted[m] as number) : ((sorted[m - 1] as number) + (sorted[m] as number)) / 2;
      }
      template = next;
    }
    this.neutral = template;
    // the irises' rest offsets: the median over the samples that have irises
    const withIris = rigPoints.filter((q) => q.length === PI);
    this.irisRest.fill(0);
    if (withIris.length > 0) {
      const col = new Float64Array(withIris.length);
      for (let a = 0; a < 4; a++) {
        withIris.forEach((q, i) => {
          this.irisOffsets(q, this.offsets);
          col[i] = this.offsets[a] as number;
        });
        const sorted = col.slice().sort();
        const m = sorted.length >> 1;
        this.irisRest[a] = sorted.length % 2 === 1 ? (sorted[m] as number) : ((sorted[m - 1] as number) + (sorted[m] as number)) / 2;
      }
    }
    const mean = new Float64Array(9);
    for (const r of rotations) for (let a = 0; a < 9; a++) mean[a] = (mean[a] as number) + (r[a] as number) / rotations.length;
    this.turned.nearestRotation(mean, this.restRotation);
    this.reset();
  }

  /** The turn calibration in force (`calibrateTurns`), or null. */
  get turns(): TurnCalibration | null {
    return this.turnInfo;
  }

  /** How this face's tracked rest shape changes as the head turns, from frames of the resting
   * face while the head turns slowly (after `calibrate`; at least `MIN_TURN_DEG` of yaw and of
   * pitch): per point, its offset from the rest shape as a quadratic in the head's angles
   * (ridge least squares), taken off later frames at their angles (clipped to the calibrated
   * range). As `ExpressionSolver.calibrate_turns` in Python. */
  calibrateTurns(samples: readonly Float64Array[], width: number, height: number): TurnCalibration {
    for (const s of samples) if (s.length !== P && s.length !== PI) throw new RangeError(`calibrateTurns: expected samples of ${P} or ${PI} numbers (468 or 478 points), got ${s.length}`);
    this.turnCoef = null;
    this.turnInfo = null;
    this.reset();
    const iris = samples.length > 0 && samples.every((s) => s.length === PI);
    const m = iris ? PI : P;
    const rest = new Float64Array(m);
    rest.set(this.neutral);
    if (iris) {
      const b = this.basis;
      for (let e = 0; e < 2; e++) {
        for (let j = 0; j < 5; j++) {
          const at = 3 * (N_MESH + 5 * e + j);
          rest[at] = (b.eyeCenters[3 * e] as number) + (this.irisRest[2 * e] as number);
          rest[at + 1] = (b.eyeCenters[3 * e + 1] as number) + (this.irisRest[2 * e + 1] as number);
          rest[at + 2] = (b.eyeCenters[3 * e + 2] as number) + b.eyeRadius;
        }
      }
    }
    const n = samples.length;
    const f = new Float64Array(n * TURN_TERMS);
    const y = new Float64Array(n * m);
    const low = Float64Array.from([Infinity, Infinity, Infinity]);
    const high = Float64Array.from([-Infinity, -Infinity, -Infinity]);
    const q = new Float64Array(PI);
    samples.forEach((s, i) => {
      const out = q.subarray(0, s.length);
      this.posed(s, width, height, this.neutral, out, i > 0); // each from the one before
      this.relativeAngles(this.angles);
      for (let a = 0; a < 3; a++) {
        low[a] = Math.min(low[a] as number, this.angles[a] as number);
        high[a] = Math.max(high[a] as number, this.angles[a] as number);
      }
      turnTerms(this.angles, this.terms);
      f.set(this.terms, i * TURN_TERMS);
      for (let p = 0; p < m; p++) y[i * m + p] = (out[p] as number) - (rest[p] as number);
      if (iris) {
        // an iris's five points move as its centre (the gaze reads the centre only)
        for (let e = 0; e < 2; e++) {
          const c = i * m + 3 * (N_MESH + 5 * e);
          for (let j = 1; j < 5; j++) for (let a = 0; a < 3; a++) y[c + 3 * j + a] = y[c + a] as number;
        }
      }
    });
    const deg = (x: number) => (x * 180) / Math.PI;
    const span = n > 0 ? [deg((high[0] as number) - (low[0] as number)), deg((high[1] as number) - (low[1] as number))] : [0, 0];
    if (n < 12 || (span[0] as number) < MIN_TURN_DEG || (span[1] as number) < MIN_TURN_DEG) {
      throw new RangeError(`turn calibration: expected at least 12 frames of the resting face with the head turning ${MIN_TURN_DEG} degrees or more left-right and up-down, got ${n} frames spanning ${(span[0] as number).toFixed(1)} degrees of yaw and ${(span[1] as number).toFixed(1)} of pitch`);
    }
    const t = TURN_TERMS;
    const a = new Float64Array(t * t);
    let mean = 0;
    for (let i = 0; i < n * t; i++) mean += (f[i] as number) * (f[i] as number);
    const lam = TURN_RIDGE * (mean / (n * t)) * n;
    for (let u = 0; u < t; u++) {
      for (let v = 0; v < t; v++) {
        let sum = 0;
        for (let i = 0; i < n; i++) sum += (f[i * t + u] as number) * (f[i * t + v] as number);
        a[u * t + v] = sum + (u === v ? lam : 0);
      }
    }
    const rhs = new Float64Array(t * m);
    for (let i = 0; i < n; i++) {
      for (let u = 0; u < t; u++) {
        const fu = f[i * t + u] as number;
        if (fu === 0) continue;
        for (let p = 0; p < m; p++) rhs[u * m + p] = (rhs[u * m + p] as number) + fu * (y[i * m + p] as number);
      }
    }
    const coef = solveSpd(a, rhs, t, m);
    let before = 0;
    let after = 0;
    for (let i = 0; i < n; i++) {
      for (let p = 0; p < m; p++) {
        let fit = 0;
        for (let u = 0; u < t; u++) fit += (f[i * t + u] as number) * (coef[u * m + p] as number);
        const v = y[i * m + p] as number;
        before += v * v;
        after += (v - fit) * (v - fit);
      }
    }
    this.turnCoef = coef;
    this.turnInfo = { frames: n, rms: [Math.sqrt(before / (n * m)), Math.sqrt(after / (n * m))], low, high };
    this.reset();
    return this.turnInfo;
  }

  /** (yaw, pitch, roll) of the fitted rotation relative to the rest rotation, R Rrestᵀ, into `out`. */
  private relativeAngles(out: Float64Array): void {
    const R = this.fit.rotation;
    const Q = this.restRotation;
    const rel = this.relative;
    for (let a = 0; a < 3; a++) {
      for (let b = 0; b < 3; b++) {
        let x = 0;
        for (let m = 0; m < 3; m++) x += (R[3 * a + m] as number) * (Q[3 * b + m] as number);
        rel[3 * a + b] = x;
      }
    }
    out[1] = Math.asin(Math.max(-1, Math.min(1, -(rel[5] as number))));
    out[0] = Math.atan2(rel[2] as number, rel[8] as number);
    out[2] = Math.atan2(rel[3] as number, rel[4] as number);
  }

  /** Take the turn calibration's offset at the fitted angles off the rig points `out`. */
  private untwist(out: Float64Array): void {
    const coef = this.turnCoef;
    const info = this.turnInfo;
    if (coef === null || info === null) return;
    this.relativeAngles(this.angles);
    for (let a = 0; a < 3; a++) this.angles[a] = Math.min(info.high[a] as number, Math.max(info.low[a] as number, this.angles[a] as number));
    turnTerms(this.angles, this.terms);
    const m = coef.length / TURN_TERMS;
    const count = Math.min(m, out.length);
    for (let u = 0; u < TURN_TERMS; u++) {
      const fu = this.terms[u] as number;
      if (fu === 0) continue;
      for (let p = 0; p < count; p++) out[p] = (out[p] as number) - fu * (coef[u * m + p] as number);
    }
  }

  /** The pose of tracked `points` against `template` (`this.fit`) and the points in the rig
   * frame (into `out`), as `shiwa.track.pose.pose_face` with the last frame's expression, less
   * the turn calibration's offset (`calibrateTurns`). */
  private posed(points: Float64Array, width: number, height: number, template: Float64Array, out: Float64Array, warm = false): void {
    const n = points.length / 3;
    const seen = this.seen.subarray(0, 3 * n);
    const cam = this.cam.subarray(0, 3 * n);
    for (let i = 0; i < n; i++) {
      seen[3 * i] = points[3 * i] as number;
      seen[3 * i + 1] = -(points[3 * i + 1] as number);
      seen[3 * i + 2] = -(points[3 * i + 2] as number);
    }
    const prior = this.basis.poseWeights;
    const fovY = this.options.fovY;
    const fit = this.fit;
    if (warm) {
      let ws = 0;
      for (let i = 0; i < fit.n; i++) ws += fit.weights[i] as number;
      warm = ws > 0;
    }
    const basis = this.basis;
    const front = (e: number, a: number) => (basis.eyeCenters[3 * e + a] as number) + (a === 2 ? basis.eyeRadius : 0);
    if (!(fovY > 0)) {
      if (warm) {
        fit.fit(template, seen, prior, this.floor, WARM_ITERATIONS, fit.weights);
        if (fit.inlierFraction < WARM_MIN_INLIERS) warm = false;
      }
      if (!warm) fit.fit(template, seen, prior, this.floor, 3);
      cam.set(seen);
      this.irisDepth(cam, n);
      fit.toRig(cam, out);
      this.untwist(out);
      return;
    }
    const focal = (0.5 * height) / Math.tan((fovY * Math.PI) / 360);
    const model = this.model;
    for (let p = 0; p < P; p++) model[p] = (template[p] as number) + (this.hasPrevModel ? (this.prevModel[p] as number) : 0);
    for (let i = N_MESH; i < n; i++) {
      const e = i < N_MESH + (n - N_MESH) / 2 ? 0 : 1; // each eye's front, once per iris point
      for (let a = 0; a < 3; a++) model[3 * i + a] = front(e, a);
    }
    const c = this.centroid;
    c.fill(0);
    let pw = 0;
    for (let i = 0; i < N_MESH; i++) {
      const wi = prior[i] as number;
      pw += wi;
      for (let a = 0; a < 3; a++) c[a] = (c[a] as number) + wi * (template[3 * i + a] as number);
    }
    for (let a = 0; a < 3; a++) c[a] = (c[a] as number) / pw;
    const cx = 0.5 * width;
    const cy = -0.5 * height;
    // the tracked points as a weak-perspective camera would see them under the current pose
    const undo = () => {
      const R = fit.rotation;
      const z0 = focal / fit.scale;
      for (let i = 0; i < n; i++) {
        const d = (R[6] as number) * ((model[3 * i] as number) - (c[0] as number)) + (R[7] as number) * ((model[3 * i + 1] as number) - (c[1] as number)) + (R[8] as number) * ((model[3 * i + 2] as number) - (c[2] as number));
        const f = Math.min(5, Math.max(0.2, 1 - d / z0));
        cam[3 * i] = cx + ((seen[3 * i] as number) - cx) * f;
        cam[3 * i + 1] = cy + ((seen[3 * i + 1] as number) - cy) * f;
        cam[3 * i + 2] = seen[3 * i + 2] as number;
      }
    };
    if (warm) {
      undo(); // with the last frame's pose
      fit.fit(template, cam, prior, this.floor, WARM_ITERATIONS, fit.weights);
      if (fit.inlierFraction < WARM_MIN_INLIERS) warm = false; // the face jumped: start afresh
    }
    if (!warm) fit.fit(template, seen, prior, this.floor, 2);
    for (let round = 0; round < (warm ? WARM_PERSPECTIVE_ROUNDS : PERSPECTIVE_ROUNDS); round++) {
      undo();
      fit.refit(template, cam, fit.weights); // the robust weights kept
    }
    this.irisDepth(cam, n);
    fit.toRig(cam, out);
    this.untwist(out);
  }

  /** The iris points' depth: their eye front's under the fitted pose (the tracker's own iris
   * depth is a guess that, through a turned head, would leak into the iris's place). */
  private irisDepth(cam: Float64Array, n: number): void {
    if (n <= N_MESH) return;
    const b = this.basis;
    const R = this.fit.rotation;
    const half = (n - N_MESH) / 2;
    for (let e = 0; e < 2; e++) {
      const fx = b.eyeCenters[3 * e] as number;
      const fy = b.eyeCenters[3 * e + 1] as number;
      const fz = (b.eyeCenters[3 * e + 2] as number) + b.eyeRadius;
      const z = this.fit.scale * ((R[6] as number) * fx + (R[7] as number) * fy + (R[8] as number) * fz) + (this.fit.translation[2] as number);
      for (let m = 0; m < half; m++) cam[3 * (N_MESH + e * half + m) + 2] = z;
    }
  }

  /** Each iris centre's (x, y) offset from its eye centre in rig points `q` (478 x 3), into
   * `out` (right x, y, left x, y), metres. */
  private irisOffsets(q: Float64Array, out: Float64Array): void {
    const c = this.basis.eyeCenters;
    for (let e = 0; e < 2; e++) {
      const at = 3 * (N_MESH + 5 * e);
      out[2 * e] = (q[at] as number) - (c[3 * e] as number);
      out[2 * e + 1] = (q[at + 1] as number) - (c[3 * e + 1] as number);
    }
  }

  /** The gaze controls from the irises of `q` (none: all 0), an eye whose `blink` is over
   * `BLINK_HOLDS_GAZE` keeping its last value, into `out`. */
  private gazeValues(q: Float64Array, n: number, blink: Float64Array, out: Float64Array): void {
    if (n <= N_MESH) {
      out.fill(0);
      return;
    }
    out.set(this.prevGaze);
    const b = this.basis;
    this.irisOffsets(q, this.offsets);
    const [gh, gv] = b.gazeAngles;
    for (let e = 0; e < 2; e++) {
      if ((blink[e] as number) > BLINK_HOLDS_GAZE) continue;
      const ang = (a: number) => Math.asin(Math.min(1, Math.max(-1, ((this.offsets[2 * e + a] as number) - (this.irisRest[2 * e + a] as number)) / (b.eyeRadius * (b.gazeGains[a] as number)))));
      const h = ang(0);
      const v = ang(1);
      // toward +X is the subject's left: out for the left eye, in for the right
      const outV = e === 1 ? h : -h;
      const values = [outV / gh, -outV / gh, v / gv, -v / gv];
      for (let d = 0; d < 4; d++) {
        const idx = this.gazeIndex[4 * e + d] as number;
        if (idx >= 0) out[idx] = deadband(Math.min(1, Math.max(0, values[d] as number)));
      }
    }
  }

  /** One frame's reading of `points` (468 x 3 pixels of a `width` x `height` image, or 478
   * with the irises) into `out` (no allocation): controls aligned with `names`. */
  solveInto(points: Float64Array, width: number, height: number, out: TrackSolution): void {
    if (points.length !== P && points.length !== PI) throw new RangeError(`expected ${P} or ${PI} numbers (468 or 478 points), got ${points.length}`);
    if (!(width > 0 && height > 0)) throw new RangeError(`expected the image's size in pixels, got ${width} x ${height}`);
    const n = points.length / 3;
    const basis = this.basis;
    const q = this.q.subarray(0, 3 * n);
    this.posed(points, width, height, this.neutral, q, this.hasPrevFit);
    const size = basis.faceSize;
    const k = this.k;
    const ng = this.gaze.length;
    const { r, w, g0r, g1r, gaze } = this;
    let rr = 0;
    for (let p = 0; p < P; p++) {
      const x = ((q[p] as number) - (this.neutral[p] as number)) / size;
      r[p] = x;
      rr += x * (w[p] as number) * x;
    }
    // the data term's projections: all the solve needs of r
    for (let i = 0; i < k; i++) {
      let s0 = 0;
      let s1 = 0;
      for (let p = 0; p < P; p++) {
        const wr = (w[p] as number) * (r[p] as number);
        s0 += (this.d0[i * P + p] as number) * wr;
        s1 += (this.d1[i * P + p] as number) * wr;
      }
      g0r[i] = s0;
      g1r[i] = s1;
    }
    // the gaze with the last frame's blink; the lids' share of it off the data
    this.gazeValues(q, n, this.prevBlink, gaze);
    this.project(gaze);
    this.controls(false);
    const now = this.blinkNow;
    for (let e = 0; e < 2; e++) now[e] = (this.blinkIndex[e] as number) >= 0 ? (this.c[this.blinkIndex[e] as number] as number) : 0;
    if ((now[0] as number > BLINK_HOLDS_GAZE) !== ((this.prevBlink[0] as number) > BLINK_HOLDS_GAZE) || ((now[1] as number) > BLINK_HOLDS_GAZE) !== ((this.prevBlink[1] as number) > BLINK_HOLDS_GAZE)) {
      this.gazeValues(q, n, now, this.regaze);
      let diff = 0;
      for (let m = 0; m < ng; m++) diff = Math.max(diff, Math.abs((this.regaze[m] as number) - (gaze[m] as number)));
      if (diff > 0.01) {
        gaze.set(this.regaze);
        this.project(gaze);
        this.controls(true);
      }
    }
    this.prevBlink.set(now);
    // |r - Gᵀ gaze - B(j) c|²_W without forming the misfit
    for (let m = 0; m < ng; m++) {
      const gm = gaze[m] as number;
      if (gm === 0) continue;
      let gwr = 0;
      for (let p = 0; p < P; p++) gwr += (this.gz[m * P + p] as number) * (w[p] as number) * (r[p] as number);
      rr -= 2 * gm * gwr;
      for (let m2 = 0; m2 < ng; m2++) rr += gm * (this.gwg[m * ng + m2] as number) * (gaze[m2] as number);
    }
    const { c, h, g } = this;
    let cg = 0;
    let chc = 0;
    for (let a = 0; a < k; a++) {
      cg += (c[a] as number) * (g[a] as number);
      let row = 0;
      for (let b = 0; b < k; b++) row += (h[a * k + b] as number) * (c[b] as number);
      chc += (c[a] as number) * row;
    }
    const residual = Math.sqrt(Math.max(0, rr - 2 * cg + chc) / (this.wsum / 3));
    const confidence = this.fit.inlierFraction / (1 + (residual / RESIDUAL_SCALE) ** 2);
    this.prev.set(c);
    this.hasPrev = true;
    // the expression's points (with the lids' gaze), for the next frame's depths
    const j = this.jawNow;
    const model = this.prevModel;
    model.fill(0);
    for (let i = 0; i < k; i++) {
      const ci = c[i] as number;
      if (ci === 0) continue;
      const a0 = this.jaw >= 0 ? (1 - j) * ci : ci;
      const a1 = this.jaw >= 0 ? j * ci : 0;
      for (let p = 0; p < P; p++) model[p] = (model[p] as number) + a0 * (this.d0[i * P + p] as number) + a1 * (this.d1[i * P + p] as number);
    }
    for (let m = 0; m < ng; m++) {
      const gm = gaze[m] as number;
      if (gm !== 0) for (let p = 0; p < P; p++) model[p] = (model[p] as number) + gm * (this.gz[m * P + p] as number);
    }
    for (let p = 0; p < P; p++) model[p] = (model[p] as number) * size;
    this.hasPrevModel = true;
    this.hasPrevFit = true;
    this.prevGaze.set(gaze);
    for (let i = 0; i < k; i++) out.controls[i] = Math.min(1, Math.max(0, c[i] as number));
    for (let m = 0; m < ng; m++) out.controls[k + m] = gaze[m] as number;
    // head angles relative to the rest rotation: R Rrestᵀ
    this.relativeAngles(this.angles);
    out.head[0] = this.angles[0] as number;
    out.head[1] = this.angles[1] as number;
    out.head[2] = this.angles[2] as number;
    out.confidence = Math.min(1, Math.max(0, confidence));
    out.residual = residual;
  }

  /** g0 = D W r − (D W Gᵀ) gaze, g1 likewise with D_open. */
  private project(gaze: Float64Array): void {
    const k = this.k;
    const ng = gaze.length;
    for (let i = 0; i < k; i++) {
      let a = this.g0r[i] as number;
      let b = this.g1r[i] as number;
      for (let m = 0; m < ng; m++) {
        a -= (this.dg0[i * ng + m] as number) * (gaze[m] as number);
        b -= (this.dg1[i * ng + m] as number) * (gaze[m] as number);
      }
      this.g0[i] = a;
      this.g1[i] = b;
    }
  }

  /** A plain-object reading (for scripts and tests; allocates). */
  solve(points: Float64Array, width = 640, height = 480): { controls: Record<string, number>; head: [number, number, number]; confidence: number; residual: number } {
    const out: TrackSolution = { controls: new Float64Array(this.names.length), head: new Float64Array(3), confidence: 0, residual: 0 };
    this.solveInto(points, width, height, out);
    const controls: Record<string, number> = {};
    this.names.forEach((n, i) => (controls[n] = out.controls[i] as number));
    return { controls, head: [out.head[0] as number, out.head[1] as number, out.head[2] as number], confidence: out.confidence, residual: out.residual };
  }

  /** The data term's normal matrix at jaw opening `j` into `h`. */
  private hessian(j: number, h: Float64Array): void {
    const n = this.k * this.k;
    if (this.jaw < 0) {
      h.set(this.h00);
      return;
    }
    const a = (1 - j) * (1 - j);
    const b = j * (1 - j);
    const c = j * j;
    for (let i = 0; i < n; i++) h[i] = a * (this.h00[i] as number) + b * (this.h01[i] as number) + c * (this.h11[i] as number);
  }

  /** The bounded least squares on the projections `g0`, `g1` into `c`, started from this
   * frame's first solution (`warm`) or the previous frame's; leaves the data term at the solved
   * opening in `h`, `g` and the opening in `jawNow`. */
  private controls(warm: boolean): void {
    const k = this.k;
    const { g0, g1, h, g, hp, gp, c, prev, hScale } = this;
    const { smoothness, sparsity } = this.options;
    const relin = this.jaw >= 0;
    // the start: this frame's first solution (warm), else the previous frame's
    let x0: Float64Array | null = warm ? c : this.hasPrev ? prev : null;
    let j = x0 === null || !relin ? 0 : (x0[this.jaw] as number);
    for (let round = 0; round < (relin ? 2 : 1); round++) {
      this.hessian(j, h);
      hp.set(h);
      for (let a = 0; a < k; a++) {
        const reg = this.hasPrev ? smoothness * (hScale[a] as number) : 0;
        hp[a * k + a] = (hp[a * k + a] as number) + reg + 1e-6 * (hScale[a] as number);
        g[a] = relin ? (1 - j) * (g0[a] as number) + j * (g1[a] as number) : (g0[a] as number);
        gp[a] = (g[a] as number) - sparsity * (hScale[a] as number) + (this.hasPrev ? reg * (prev[a] as number) : 0);
      }
      this.box.solve(hp, gp, x0, c);
      x0 = c;
      if (!relin || Math.abs((c[this.jaw] as number) - j) < RELINEARISE_STEP) break;
      j = c[this.jaw] as number;
    }
    if (relin && (c[this.jaw] as number) !== j) {
      j = c[this.jaw] as number;
      this.hessian(j, h);
      for (let a = 0; a < k; a++) g[a] = (1 - j) * (g0[a] as number) + j * (g1[a] as number);
    }
    this.jawNow = j;
  }
}
