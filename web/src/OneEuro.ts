/**
 * The One-Euro filter (Casiez, Roussel and Vogel, "1 Euro Filter", CHI 2012), one per channel
 * of a group: a low-pass whose cutoff rises with the signal's speed, so slow motion is smoothed
 * (little jitter) and fast motion follows (little lag):
 *
 *   alpha(fc, dt) = 1 / (1 + 1 / (2 pi fc dt))
 *   dx^ = dx^_prev + alpha(dCutoff, dt) (dx - dx^_prev),  dx = (x - x^_prev) / dt
 *   fc  = minCutoff + beta |dx^|
 *   x^  = x^_prev + alpha(fc, dt) (x - x^_prev)
 */

export interface OneEuroOptions {
  /** Hz: the cutoff at rest (lower: smoother, more lag) */
  minCutoff?: number;
  /** how fast the cutoff rises with speed (higher: less lag in fast motion) */
  beta?: number;
  /** Hz: the cutoff of the speed estimate */
  dCutoff?: number;
}

export const ONE_EURO_DEFAULTS: Required<OneEuroOptions> = { minCutoff: 1.5, beta: 0.3, dCutoff: 1.0 };

function alpha(cutoff: number, dt: number): number {
  return 1 / (1 + 1 / (2 * Math.PI * cutoff * dt));
}

export class OneEuro {
  readonly options: Required<OneEuroOptions>;
  private readonly x: Float64Array;
  private readonly dx: Float64Array;
  private primed = false;

  constructor(channels: number, options: OneEuroOptions = {}) {
    this.options = { ...ONE_EURO_DEFAULTS, ...options };
    this.x = new Float64Array(channels);
    this.dx = new Float64Array(channels);
  }

  get channels(): number {
    return this.x.length;
  }

  reset(): void {
    this.primed = false;
  }

  /** Filters `values` in place (dt seconds since the previous call). */
  filter(values: Float64Array, dt: number): void {
    const { minCutoff, beta, dCutoff } = this.options;
    const n = Math.min(values.length, this.x.length);
    if (!this.primed || !(dt > 0)) {
      for (let i = 0; i < n; i++) {
        this.x[i] = values[i] as number;
        this.dx[i] = 0;
      }
      this.primed = true;
      return;
    }
    const ad = alpha(dCutoff, dt);
    for (let i = 0; i < n; i++) {
      const prev = this.x[i] as number;
      const v = values[i] as number;
      const d = (this.dx[i] as number) + ad * ((v - prev) / dt - (this.dx[i] as number));
      this.dx[i] = d;
      const out = prev + alpha(minCutoff + beta * Math.abs(d), dt) * (v - prev);
      this.x[i] = out;
      values[i] = out;
    }
  }
}
