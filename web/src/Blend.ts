/**
 * The blending functions of the time-varying homotopy (eq. 7-9), as in `shiwa.blend`:
 * `R_k(v; n) = a v^k / (a v^k + (1 - v)^k)` with `a = 1 + n`; order 1 is eq. 7, order 2 eq. 8.
 * At n = -1 (a = 0) R is 0 on [0, 1) and R(1) = 1, so the end points always hold.
 */
export class Blend {
  /** R_k(v; n) for v in [0, 1], n >= -1, integer order >= 1 (not checked: hot path). */
  static value(v: number, n: number, order: number): number {
    const a = 1 + n;
    if (a === 0) return v === 1 ? 1 : 0;
    let p = 1;
    let q = 1;
    const w = 1 - v;
    for (let i = 0; i < order; i++) {
      p *= v;
      q *= w;
    }
    const num = a * p;
    return num / (num + q);
  }

  /** Throws a RangeError naming what was expected when (n, order) is outside the domain. */
  static check(n: number, order: number): void {
    if (!Number.isFinite(n) || n < -1) throw new RangeError(`expected a finite n >= -1, got ${n}`);
    if (!Number.isInteger(order) || order < 1) throw new RangeError(`expected an integer order >= 1, got ${order}`);
  }
}
