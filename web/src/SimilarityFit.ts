/**
 * The head's pose from tracked points, the twin of `shiwa.track.pose`: a robust similarity
 * `camera ≈ scale · R · rig + t`, fitted by weighted least squares inside iteratively
 * reweighted least squares with Tukey's biweight, so points an expression moves lose their say.
 *
 * The weighted least-squares rotation is Horn's (1987) closed form with unit quaternions: the
 * eigenvector of the largest eigenvalue of a symmetric 4 x 4 matrix built from the weighted
 * cross-covariance. It is the same proper rotation as Umeyama's SVD with its reflection
 * correction (which `shiwa.track.pose` uses), and the largest eigenvalue is the same
 * `Σ σ_i d_i`, so the scale agrees too. No allocation per fit.
 */

export const TUKEY_C = 4.685;

export interface SimilarityFitOptions {
  /** reweighting rounds after the first weighted fit */
  iterations?: number;
  /** the residual scale's floor, in rig units (times the fitted scale) */
  noiseFloor?: number;
}

export const SIMILARITY_FIT_DEFAULTS: Required<SimilarityFitOptions> = { iterations: 3, noiseFloor: 1e-4 };

/** Pose input that cannot be fitted; the message says what came. */
export class SimilarityFitError extends Error {
  override readonly name = "SimilarityFitError";
}

/** Eigen-decomposition of a symmetric 4 x 4 matrix (cyclic Jacobi), in place: `a` ends
 * diagonal (the eigenvalues), `v`'s columns the eigenvectors. */
function jacobi4(a: Float64Array, v: Float64Array): void {
  v.fill(0);
  v[0] = v[5] = v[10] = v[15] = 1;
  for (let sweep = 0; sweep < 50; sweep++) {
    let off = 0;
    for (let p = 0; p < 4; p++) for (let q = p + 1; q < 4; q++) off += (a[4 * p + q] as number) ** 2;
    if (off < 1e-30) return;
    for (let p = 0; p < 4; p++) {
      for (let q = p + 1; q < 4; q++) {
        const apq = a[4 * p + q] as number;
        if (Math.abs(apq) < 1e-300) continue;
        const theta = ((a[4 * q + q] as number) - (a[4 * p + p] as number)) / (2 * apq);
        const t = Math.sign(theta || 1) / (Math.abs(theta) + Math.sqrt(theta * theta + 1));
        const c = 1 / Math.sqrt(t * t + 1);
        const s = t * c;
        for (let k = 0; k < 4; k++) {
          const akp = a[4 * k + p] as number;
          const akq = a[4 * k + q] as number;
          a[4 * k + p] = c * akp - s * akq;
          a[4 * k + q] = s * akp + c * akq;
        }
        for (let k = 0; k < 4; k++) {
          const apk = a[4 * p + k] as number;
          const aqk = a[4 * q + k] as number;
          a[4 * p + k] = c * apk - s * aqk;
          a[4 * q + k] = s * apk + c * aqk;
        }
        for (let k = 0; k < 4; k++) {
          const vkp = v[4 * k + p] as number;
          const vkq = v[4 * k + q] as number;
          v[4 * k + p] = c * vkp - s * vkq;
          v[4 * k + q] = s * vkp + c * vkq;
        }
      }
    }
  }
}

export class SimilarityFit {
  readonly options: Required<SimilarityFitOptions>;
  scale = 1;
  /** (3, 3) row-major proper rotation */
  readonly rotation = new Float64Array(9);
  readonly translation = new Float64Array(3);
  /** (N,) the final robust weights times the prior weights */
  readonly weights: Float64Array;
  inlierFraction = 1;
  private readonly residuals: Float64Array;
  private readonly sorted: Float64Array;
  private readonly n4 = new Float64Array(16);
  private readonly v4 = new Float64Array(16);

  constructor(readonly n: number, options: SimilarityFitOptions = {}) {
    this.options = { ...SIMILARITY_FIT_DEFAULTS, ...options };
    this.weights = new Float64Array(n);
    this.residuals = new Float64Array(n);
    this.sorted = new Float64Array(n);
  }

  /** Fit `camera ≈ scale R rig + t` ((N, 3) flat arrays) with `prior` (N,) weights; the first
   * weighted fit uses `start` (N,) where given (the last frame's robust weights, which may be
   * this fit's own `weights`), else `prior`. */
  fit(rig: Float64Array, camera: Float64Array, prior: Float64Array, noiseFloor = this.options.noiseFloor, iterations = this.options.iterations, start?: Float64Array): this {
    const n = this.n;
    let priorSum = 0;
    for (let i = 0; i < n; i++) {
      const p = prior[i] as number;
      if (!(p >= 0)) throw new SimilarityFitError(`expected non-negative pose weights, got ${p} at point ${i}`);
      priorSum += p;
    }
    if (!(priorSum > 0)) throw new SimilarityFitError("expected pose weights with a positive sum, got none positive");
    const w = this.weights;
    if (start === undefined) w.set(prior);
    else if (start !== w) w.set(start.subarray(0, n));
    this.weighted(rig, camera, w);
    for (let it = 0; it < iterations; it++) {
      const res = this.residuals;
      let used = 0;
      for (let i = 0; i < n; i++) {
        res[i] = this.residual(rig, camera, i);
        if ((prior[i] as number) > 0) this.sorted[used++] = res[i] as number;
      }
      const sigma = 1.4826 * median(this.sorted.subarray(0, used));
      const floor = noiseFloor * this.scale;
      const scale = TUKEY_C * Math.max(sigma, floor);
      let wsum = 0;
      for (let i = 0; i < n; i++) {
        const u = (res[i] as number) / scale;
        w[i] = (prior[i] as number) * (u < 1 ? (1 - u * u) ** 2 : 0);
        wsum += w[i] as number;
      }
      if (wsum <= 1e-9 * priorSum) {
        w.set(prior);
        break;
      }
      this.weighted(rig, camera, w);
    }
    if (!(Number.isFinite(this.scale) && this.scale > 0)) throw new SimilarityFitError(`expected a positive finite face scale from the pose fit, got ${this.scale}`);
    let wsum = 0;
    for (let i = 0; i < n; i++) wsum += w[i] as number;
    this.inlierFraction = wsum / priorSum;
    return this;
  }

  /** |camera_i - (scale R rig_i + t)| */
  private residual(rig: Float64Array, camera: Float64Array, i: number): number {
    const r = this.rotation;
    const s = this.scale;
    const x = rig[3 * i] as number;
    const y = rig[3 * i + 1] as number;
    const z = rig[3 * i + 2] as number;
    let sum = 0;
    for (let a = 0; a < 3; a++) {
      const m = s * ((r[3 * a] as number) * x + (r[3 * a + 1] as number) * y + (r[3 * a + 2] as number) * z) + (this.translation[a] as number);
      const d = (camera[3 * i + a] as number) - m;
      sum += d * d;
    }
    return Math.sqrt(sum);
  }

  /** The weighted least-squares similarity with weights `w` (N,), no reweighting (Horn's
   * quaternion form); `weights` and `inlierFraction` are left as they are. */
  refit(src: Float64Array, dst: Float64Array, w: Float64Array): this {
    this.weighted(src, dst, w);
    return this;
  }

  /** The proper rotation nearest to `m` (3, 3) row-major (maximising tr(Rᵀ m): the polar
   * factor, as `u diag(1, 1, det(u vᵀ)) vᵀ` of m's SVD), into `out`. */
  nearestRotation(m: ArrayLike<number>, out: Float64Array): Float64Array {
    // C = m: S_ab = C_ba
    this.horn(m[0] as number, m[3] as number, m[6] as number, m[1] as number, m[4] as number, m[7] as number, m[2] as number, m[5] as number, m[8] as number, out);
    return out;
  }

  /** Horn's step: from S_ab (source axis a, destination axis b) the rotation maximising
   * tr(Rᵀ C) with C_ba = S_ab, into `R`; returns the maximum. */
  private horn(sxx: number, sxy: number, sxz: number, syx: number, syy: number, syz: number, szx: number, szy: number, szz: number, R: Float64Array): number {
    const N = this.n4;
    N[0] = sxx + syy + szz; N[1] = syz - szy; N[2] = szx - sxz; N[3] = sxy - syx;
    N[5] = sxx - syy - szz; N[6] = sxy + syx; N[7] = szx + sxz;
    N[10] = -sxx + syy - szz; N[11] = syz + szy;
    N[15] = -sxx - syy + szz;
    N[4] = N[1] as number; N[8] = N[2] as number; N[12] = N[3] as number;
    N[9] = N[6] as number; N[13] = N[7] as number; N[14] = N[11] as number;
    jacobi4(N, this.v4);
    let best = 0;
    for (let k = 1; k < 4; k++) if ((N[5 * k] as number) > (N[5 * best] as number)) best = k;
    const V = this.v4;
    const q0 = V[best] as number, q1 = V[4 + best] as number, q2 = V[8 + best] as number, q3 = V[12 + best] as number;
    R[0] = q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3; R[1] = 2 * (q1 * q2 - q0 * q3); R[2] = 2 * (q1 * q3 + q0 * q2);
    R[3] = 2 * (q2 * q1 + q0 * q3); R[4] = q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3; R[5] = 2 * (q2 * q3 - q0 * q1);
    R[6] = 2 * (q3 * q1 - q0 * q2); R[7] = 2 * (q3 * q2 + q0 * q1); R[8] = q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3;
    return N[5 * best] as number;
  }

  /** The weighted least-squares similarity (Horn's quaternion form). */
  private weighted(src: Float64Array, dst: Float64Array, w: Float64Array): void {
    const n = this.n;
    let wsum = 0;
    let msx = 0, msy = 0, msz = 0, mdx = 0, mdy = 0, mdz = 0;
    for (let i = 0; i < n; i++) {
      const wi = w[i] as number;
      wsum += wi;
      msx += wi * (src[3 * i] as number); msy += wi * (src[3 * i + 1] as number); msz += wi * (src[3 * i + 2] as number);
      mdx += wi * (dst[3 * i] as number); mdy += wi * (dst[3 * i + 1] as number); mdz += wi * (dst[3 * i + 2] as number);
    }
    msx /= wsum; msy /= wsum; msz /= wsum; mdx /= wsum; mdy /= wsum; mdz /= wsum;
    // S_ab = Σ w a_a b_b / wsum (a: source centred, b: destination centred); var = Σ w |a|^2 / wsum
    let sxx = 0, sxy = 0, sxz = 0, syx = 0, syy = 0, syz = 0, szx = 0, szy = 0, szz = 0, vr = 0;
    for (let i = 0; i < n; i++) {
      const wi = w[i] as number;
      if (wi === 0) continue;
      const ax = (src[3 * i] as number) - msx, ay = (src[3 * i + 1] as number) - msy, az = (src[3 * i + 2] as number) - msz;
      const bx = (dst[3 * i] as number) - mdx, by = (dst[3 * i + 1] as number) - mdy, bz = (dst[3 * i + 2] as number) - mdz;
      sxx += wi * ax * bx; sxy += wi * ax * by; sxz += wi * ax * bz;
      syx += wi * ay * bx; syy += wi * ay * by; syz += wi * ay * bz;
      szx += wi * az * bx; szy += wi * az * by; szz += wi * az * bz;
      vr += wi * (ax * ax + ay * ay + az * az);
    }
    const R = this.rotation;
    const lambda = this.horn(sxx / wsum, sxy / wsum, sxz / wsum, syx / wsum, syy / wsum, syz / wsum, szx / wsum, szy / wsum, szz / wsum, R);
    this.scale = lambda / (vr / wsum);
    const s = this.scale;
    this.translation[0] = mdx - s * ((R[0] as number) * msx + (R[1] as number) * msy + (R[2] as number) * msz);
    this.translation[1] = mdy - s * ((R[3] as number) * msx + (R[4] as number) * msy + (R[5] as number) * msz);
    this.translation[2] = mdz - s * ((R[6] as number) * msx + (R[7] as number) * msy + (R[8] as number) * msz);
  }

  /** (N, 3) camera points -> the rig frame: `R^T (camera - t) / scale`, into `out`. */
  toRig(camera: Float64Array, out: Float64Array): Float64Array {
    const R = this.rotation;
    const s = this.scale;
    const t = this.translation;
    for (let i = 0; 3 * i < camera.length; i++) {
      const x = (camera[3 * i] as number) - (t[0] as number);
      const y = (camera[3 * i + 1] as number) - (t[1] as number);
      const z = (camera[3 * i + 2] as number) - (t[2] as number);
      out[3 * i] = ((R[0] as number) * x + (R[3] as number) * y + (R[6] as number) * z) / s;
      out[3 * i + 1] = ((R[1] as number) * x + (R[4] as number) * y + (R[7] as number) * z) / s;
      out[3 * i + 2] = ((R[2] as number) * x + (R[5] as number) * y + (R[8] as number) * z) / s;
    }
    return out;
  }

  /** (yaw, pitch, roll) radians of `rotation = Ry(yaw) Rx(pitch) Rz(roll)`, into `out`. */
  headAngles(out: Float64Array): Float64Array {
    const r = this.rotation;
    out[1] = Math.asin(Math.max(-1, Math.min(1, -(r[5] as number))));
    out[0] = Math.atan2(r[2] as number, r[8] as number);
    out[2] = Math.atan2(r[3] as number, r[4] as number);
    return out;
  }
}

/** numpy's median (the mean of the two middle values for an even count); sorts `a` in place. */
export function median(a: Float64Array): number {
  if (a.length === 0) return NaN;
  a.sort();
  const m = a.length >> 1;
  return a.length % 2 === 1 ? (a[m] as number) : ((a[m - 1] as number) + (a[m] as number)) / 2;
}
