/**
 * The square an eye is cut from for MediaPipe's iris model, as its iris graph places it: the
 * box of the eye's two corners, squared on its long side and grown 2.3 times, turned along the
 * corners; the subject's left eye mirrored (the model knows one eye). `toCrop` is the picture's
 * map into the model's `input` x `input` square (a 2D affine, as a canvas's `setTransform`
 * takes it), `toImage` its inverse for the points the model returns.
 */

/** the eye square's side, times the span of the eye's corners (MediaPipe's iris graph) */
export const EYE_SCALE = 2.3;

export interface EyeSquare {
  /** centre (pixels), side (pixels), turn (radians), mirrored horizontally */
  cx: number;
  cy: number;
  side: number;
  angle: number;
  mirrored: boolean;
}

/** The square of the eye whose corners are (ax, ay) -> (bx, by) (pixels), or null when the
 * corners are under a pixel apart. */
export function eyeSquare(ax: number, ay: number, bx: number, by: number, mirrored: boolean): EyeSquare | null {
  const side = EYE_SCALE * Math.max(Math.abs(bx - ax), Math.abs(by - ay));
  if (!(side > 1)) return null;
  return { cx: (ax + bx) / 2, cy: (ay + by) / 2, side, angle: Math.atan2(by - ay, bx - ax), mirrored };
}

/** [a, b, c, d, e, f]: crop = (a x + c y + e, b x + d y + f) for a picture point (x, y), i.e.
 * input/2 + (input/side) Mirror Rot(-angle) (p - centre). */
export function toCrop(sq: EyeSquare, input: number): [number, number, number, number, number, number] {
  const k = input / sq.side;
  const m = sq.mirrored ? -1 : 1;
  const c = Math.cos(sq.angle);
  const s = Math.sin(sq.angle);
  // Rot(-angle) = [[c, s], [-s, c]]; the mirror flips the first row
  const a = m * k * c;
  const cc = m * k * s;
  const b = -k * s;
  const d = k * c;
  return [a, b, cc, d, input / 2 - a * sq.cx - cc * sq.cy, input / 2 - b * sq.cx - d * sq.cy];
}

/** A point (u, v) of the model's square back into the picture (pixels). */
export function toImage(sq: EyeSquare, input: number, u: number, v: number): [number, number] {
  const k = sq.side / input;
  const dx = (sq.mirrored ? -1 : 1) * (u - input / 2) * k;
  const dy = (v - input / 2) * k;
  const c = Math.cos(sq.angle);
  const s = Math.sin(sq.angle);
  return [sq.cx + c * dx - s * dy, sq.cy + s * dx + c * dy];
}
