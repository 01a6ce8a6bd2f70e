import { BoxLeastSquares } from "./BoxLeastSquares";
import type { TrackSolution, TrackSolver } from "./FaceSend";
import { SimilarityFit } from "./SimilarityFit";
import { N_MESH, type SolverBasis } from "./SolverBasis";

/**
 * Tracked points -> ARKit controls and head pose: the twin of `shiwa.track.solver.
 * ExpressionSolver` (the same steps, held to Python's answers by the unit tests):
 *
 * 1. the head pose, a robust similarity from the rest points onto the tracked ones
 *    (`SimilarityFit`, weighted by the basis's `pose_weights`);
 * 2. the points brought back into the rig frame, minus the rest points: the expression's
 *    displacement `r`, in face sizes;
 * 3. the controls by bounded least squares (`BoxLeastSquares`):
 *    `min 1/2 |B(j) c - r|²_W + Σ h_k (smoothness/2 (c_k - c_prev_k)² + sparsity c_k)`,
 *    `0 ≤ c ≤ 1`, with `B(j) = (1 - j) D + j D_open` for the jaw opening `j`, re-read and
 *    solved again once.
 *
 * The page's tracker gives the 468 mesh points without irises, so the gaze controls stay 0
 * here (as Python's solver leaves them for points without irises).
 */

export interface ExpressionSolverOptions {
  /** weight of the previous frame's values against this frame's data (>= 0) */
  smoothness?: number;
  /** pull of each control toward 0 (>= 0) */
  sparsity?: number;
}

export const EXPRESSION_SOLVER_DEFAULTS: Required<ExpressionSolverOptions> = { smoothness: 0.1, sparsity: 0.002 };

/** the tracker's point noise the pose fit expects at least, in face sizes */
export const POSE_NOISE = 0.004;
/** residual (face sizes) at which the confidence has halved on account of the misfit */
export const RESIDUAL_SCALE = 0.02;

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
  private readonly cam = new Float64Array(P);
  private readonly q = new Float64Array(P);
  private readonly r = new Float64Array(P);
  private readonly g0: Float64Array;
  private readonly g1: Float64Array;
  private readonly h: Float64Array;
  private readonly g: Float64Array;
  private readonly c: Float64Array;
  private readonly prev: Float64Array;
  private hasPrev = false;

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
    this.c = new Float64Array(k);
    this.prev = new Float64Array(k);
  }

  /** Forget the previous frame (after a lost face): no smoothness toward it. */
  reset(): void {
    this.hasPrev = false;
  }

  /** The person's rest shape from frames of their resting face looking ahead (each (468, 3)
   * pixels): each posed onto the current rest shape, brought into the rig frame, twice; the
   * rest shape becomes their per-coordinate median. */
  calibrate(samples: readonly Float64Array[]): void {
    if (samples.length === 0) throw new RangeError("calibrate: expected at least one sample of 468 points, got none");
    for (const s of samples) if (s.length < P) throw new RangeError(`calibrate: expected samples of ${P} numbers (468 points), got ${s.length}`);
    const rigPoints = samples.map(() => new Float64Array(P));
    const column = new Float64Array(samples.length);
    let template = this.basis.neutral;
    for (let pass = 0; pass < 2; pass++) {
      samples.forEach((s, i) => {
        this.cameraPoints(s);
        this.fit.fit(template, this.cam, this.basis.poseWeights, this.floor);
        this.fit.toRig(this.cam, rigPoints[i] as Float64Array);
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
    this.reset();
  }

  /** tracker pixels (x right, y down, z away) -> (x, -y, -z) */
  private cameraPoints(points: Float64Array): void {
    for (let i = 0; i < N_MESH; i++) {
      this.cam[3 * i] = points[3 * i] as number;
      this.cam[3 * i + 1] = -(points[3 * i + 1] as number);
      this.cam[3 * i + 2] = -(points[3 * i + 2] as number);
    }
  }

  /** One frame's reading into `out` (no allocation): controls aligned with `names`. */
  solveInto(points: Float64Array, _width: number, _height: number, out: TrackSolution): void {
    if (points.length < P) throw new RangeError(`expected ${P} numbers (468 points), got ${points.length}`);
    const basis = this.basis;
    this.cameraPoints(points);
    const fit = this.fit.fit(this.neutral, this.cam, basis.poseWeights, this.floor);
    fit.toRig(this.cam, this.q);
    const size = basis.faceSize;
    for (let p = 0; p < P; p++) this.r[p] = ((this.q[p] as number) - (this.neutral[p] as number)) / size;
    this.controls();
    // the misfit and the confidence
    const k = this.k;
    const c = this.c;
    const j = this.jaw >= 0 ? (c[this.jaw] as number) : 0;
    let num = 0;
    let wsum = 0;
    for (let p = 0; p < P; p++) {
      let model = 0;
      for (let i = 0; i < k; i++) {
        const ci = c[i] as number;
        if (ci === 0) continue;
        model += this.jaw >= 0 ? (1 - j) * ci * (this.d0[i * P + p] as number) + j * ci * (this.d1[i * P + p] as number) : ci * (this.d0[i * P + p] as number);
      }
      const m = (this.r[p] as number) - model;
      const wp = this.w[p] as number;
      num += wp * m * m;
      wsum += wp;
    }
    const residual = Math.sqrt(num / (wsum / 3));
    const confidence = fit.inlierFraction / (1 + (residual / RESIDUAL_SCALE) ** 2);
    this.prev.set(c);
    this.hasPrev = true;
    for (let i = 0; i < k; i++) out.controls[i] = Math.min(1, Math.max(0, c[i] as number));
    for (let i = k; i < this.names.length; i++) out.controls[i] = 0; // gaze: no irises
    fit.headAngles(out.head);
    out.confidence = Math.min(1, Math.max(0, confidence));
    out.residual = residual;
  }

  /** A plain-object reading (for scripts and tests; allocates). */
  solve(points: Float64Array): { controls: Record<string, number>; head: [number, number, number]; confidence: number; residual: number } {
    const out: TrackSolution = { controls: new Float64Array(this.names.length), head: new Float64Array(3), confidence: 0, residual: 0 };
    this.solveInto(points, 0, 0, out);
    const controls: Record<string, number> = {};
    this.names.forEach((n, i) => (controls[n] = out.controls[i] as number));
    return { controls, head: [out.head[0] as number, out.head[1] as number, out.head[2] as number], confidence: out.confidence, residual: out.residual };
  }

  /** The bounded least squares for `r` into `c` (warm-started from the previous frame). */
  private controls(): void {
    const k = this.k;
    const { r, g0, g1, h, g, c, prev, hScale } = this;
    const { smoothness, sparsity } = this.options;
    for (let i = 0; i < k; i++) {
      let s0 = 0;
      let s1 = 0;
      for (let p = 0; p < P; p++) {
        const wr = (this.w[p] as number) * (r[p] as number);
        s0 += (this.d0[i * P + p] as number) * wr;
        s1 += (this.d1[i * P + p] as number) * wr;
      }
      g0[i] = s0;
      g1[i] = s1;
    }
    const hasJaw = this.jaw >= 0;
    let j = !this.hasPrev || !hasJaw ? 0 : (prev[this.jaw] as number);
    let x0: Float64Array | null = this.hasPrev ? prev : null;
    for (let round = 0; round < (hasJaw ? 2 : 1); round++) {
      for (let a = 0; a < k; a++) {
        for (let b = 0; b < k; b++) {
          const ab = a * k + b;
          h[ab] = hasJaw ? (1 - j) ** 2 * (this.h00[ab] as number) + j * (1 - j) * (this.h01[ab] as number) + j * j * (this.h11[ab] as number) : (this.h00[ab] as number);
        }
        const reg = this.hasPrev ? smoothness * (hScale[a] as number) : 0;
        h[a * k + a] = (h[a * k + a] as number) + reg + 1e-6 * (hScale[a] as number);
        g[a] = (hasJaw ? (1 - j) * (g0[a] as number) + j * (g1[a] as number) : (g0[a] as number)) - sparsity * (hScale[a] as number) + (this.hasPrev ? reg * (prev[a] as number) : 0);
      }
      this.box.solve(h, g, x0, c);
      x0 = c;
      if (!hasJaw || Math.abs((c[this.jaw] as number) - j) < 1e-3) break;
      j = c[this.jaw] as number;
    }
  }
}
