/**
 * argmin `1/2 xᵀ h x − gᵀ x` over `0 ≤ x ≤ 1`, by the primal active-set method of
 * `shiwa.track.solver.box_least_squares` step for step (the same free set, the same bound
 * crossed first, the same bound released), so both give the same answer. `h` (K, K) symmetric
 * positive definite, row-major. The free subsystem is solved by Cholesky in scratch buffers
 * made once: no allocation per solve.
 */

export class BoxLeastSquares {
  private readonly lo: Uint8Array;
  private readonly hi: Uint8Array;
  private readonly free: Int32Array;
  private readonly a: Float64Array;
  private readonly rhs: Float64Array;
  private readonly xf: Float64Array;
  private readonly viol: Float64Array;

  constructor(readonly k: number) {
    this.lo = new Uint8Array(k);
    this.hi = new Uint8Array(k);
    this.free = new Int32Array(k);
    this.a = new Float64Array(k * k);
    this.rhs = new Float64Array(k);
    this.xf = new Float64Array(k);
    this.viol = new Float64Array(k);
  }

  /** Solves into `x`, starting from `x0` (clipped; its values at 0 or 1 start on the bounds;
   * null: all 0). `x` may be `x0`. */
  solve(h: Float64Array, g: Float64Array, x0: Float64Array | null, x: Float64Array, maxIter = 4 * this.k + 8): Float64Array {
    const k = this.k;
    const { lo, hi, free, xf } = this;
    let gmax = 0;
    for (let i = 0; i < k; i++) {
      const v = x0 === null ? 0 : Math.min(1, Math.max(0, x0[i] as number));
      lo[i] = v <= 0 ? 1 : 0;
      hi[i] = v >= 1 ? 1 : 0;
      x[i] = v;
      gmax = Math.max(gmax, Math.abs(g[i] as number));
    }
    const tol = 1e-10 * Math.max(1, gmax);
    let released = false;
    for (let iter = 0; iter < maxIter; iter++) {
      let nf = 0;
      for (let i = 0; i < k; i++) if (lo[i] === 0 && hi[i] === 0) free[nf++] = i;
      if (nf > 0) {
        this.solveFree(h, g, nf);
        let crossed = false;
        for (let m = 0; m < nf; m++) if ((xf[m] as number) < 0 || (xf[m] as number) > 1) crossed = true;
        if (crossed) {
          // step toward the free optimum up to the first bound it crosses; fix that one
          let best = -1;
          let alphaMin = Infinity;
          for (let m = 0; m < nf; m++) {
            const j = free[m] as number;
            const d = (xf[m] as number) - (x[j] as number);
            const below = (xf[m] as number) < 0;
            const above = (xf[m] as number) > 1;
            const alpha = below ? -(x[j] as number) / d : above ? (1 - (x[j] as number)) / d : Infinity;
            if (best < 0 || alpha < alphaMin) {
              alphaMin = alpha; // the first smallest, as numpy's argmin
              best = m;
            }
          }
          const step = Math.min(1, Math.max(0, alphaMin));
          for (let m = 0; m < nf; m++) {
            const j = free[m] as number;
            x[j] = (x[j] as number) + step * ((xf[m] as number) - (x[j] as number));
          }
          const j = free[best] as number;
          if ((xf[best] as number) > 1) {
            x[j] = 1;
            hi[j] = 1;
          } else {
            x[j] = 0;
            lo[j] = 1;
          }
          for (let i = 0; i < k; i++) x[i] = Math.min(1, Math.max(0, x[i] as number));
          continue;
        }
        for (let m = 0; m < nf; m++) x[free[m] as number] = xf[m] as number;
      }
      // the bounds the gradient wants to leave: all of them on the first release (a warm
      // start's active set is mostly right), then the most violated ones only
      const viol = this.viol;
      let worst = 0;
      for (let i = 0; i < k; i++) {
        let grad = -(g[i] as number);
        for (let j = 0; j < k; j++) grad += (h[i * k + j] as number) * (x[j] as number);
        const v = lo[i] === 1 ? -grad : hi[i] === 1 ? grad : 0;
        viol[i] = v;
        if (v > worst) worst = v;
      }
      if (worst <= tol) return x;
      for (let i = 0; i < k; i++) {
        if (released ? (viol[i] as number) >= worst : (viol[i] as number) > tol) {
          lo[i] = 0;
          hi[i] = 0;
        }
      }
      released = true;
    }
    return x;
  }

  /** xf = h[f, f]⁻¹ (g[f] − Σ_{j at 1} h[f, j]) by Cholesky. */
  private solveFree(h: Float64Array, g: Float64Array, nf: number): void {
    const k = this.k;
    const { a, rhs, xf, free, hi } = this;
    for (let m = 0; m < nf; m++) {
      const i = free[m] as number;
      let r = g[i] as number;
      for (let j = 0; j < k; j++) if (hi[j] === 1) r -= h[i * k + j] as number;
      rhs[m] = r;
      for (let n = 0; n <= m; n++) a[m * nf + n] = h[i * k + (free[n] as number)] as number;
    }
    // a = L Lᵀ (lower triangle, in place)
    for (let m = 0; m < nf; m++) {
      for (let n = 0; n <= m; n++) {
        let s = a[m * nf + n] as number;
        for (let p = 0; p < n; p++) s -= (a[m * nf + p] as number) * (a[n * nf + p] as number);
        a[m * nf + n] = m === n ? Math.sqrt(Math.max(s, 1e-300)) : s / (a[n * nf + n] as number);
      }
    }
    for (let m = 0; m < nf; m++) {
      let s = rhs[m] as number;
      for (let p = 0; p < m; p++) s -= (a[m * nf + p] as number) * (xf[p] as number);
      xf[m] = s / (a[m * nf + m] as number);
    }
    for (let m = nf - 1; m >= 0; m--) {
      let s = xf[m] as number;
      for (let p = m + 1; p < nf; p++) s -= (a[p * nf + m] as number) * (xf[p] as number);
      xf[m] = s / (a[m * nf + m] as number);
    }
  }
}
