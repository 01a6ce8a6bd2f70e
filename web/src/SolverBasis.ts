/**
 * The expression solver's basis, as `shiwa.track.basis.SolverBasis.to_dict` writes it (served
 * at `track/basis.json`): what each control does to the 468 tracked points of the canonical
 * face, in its rig frame (metres). Arrays are flat, in numpy's C order.
 */

export const BASIS_FORMAT = "shiwa-solver-basis";
export const BASIS_VERSION = 1;
export const N_MESH = 468;

/** A basis that is not what `to_dict` writes; the message names the field and what came. */
export class SolverBasisError extends Error {
  override readonly name = "SolverBasisError";
}

export class SolverBasis {
  private constructor(
    readonly controls: readonly string[],
    readonly gazeControls: readonly string[],
    /** (468, 3) */
    readonly neutral: Float64Array,
    /** (K, 468, 3) */
    readonly displacements: Float64Array,
    readonly openDisplacements: Float64Array,
    /** (8, 468, 3) */
    readonly gazeDisplacements: Float64Array,
    /** (468, 3) */
    readonly pointWeights: Float64Array,
    /** (468,) */
    readonly poseWeights: Float64Array,
    /** (2, 3) the subject's right eye, then the left */
    readonly eyeCenters: Float64Array,
    readonly eyeRadius: number,
    readonly gazeAngles: readonly [number, number],
    readonly faceSize: number,
    readonly key: string,
    /** (horizontal, vertical) how far the tracked iris centre moves for an eye turn, over the
     * eye's radius (1, 1 when the file has none) */
    readonly gazeGains: readonly [number, number],
  ) {}

  static fromJson(d: unknown): SolverBasis {
    if (typeof d !== "object" || d === null || Array.isArray(d)) throw new SolverBasisError(`expected a solver basis object, got ${Array.isArray(d) ? "an array" : typeof d}`);
    const o = d as Record<string, unknown>;
    if (o["format"] !== BASIS_FORMAT) throw new SolverBasisError(`expected format ${JSON.stringify(BASIS_FORMAT)}, got ${JSON.stringify(o["format"])}`);
    if (o["version"] !== BASIS_VERSION) throw new SolverBasisError(`expected solver basis version ${BASIS_VERSION}, got ${JSON.stringify(o["version"])}`);
    const names = (key: string): string[] => {
      const v = o[key];
      if (!Array.isArray(v) || !v.every((x) => typeof x === "string")) throw new SolverBasisError(`${key}: expected a list of names, got ${JSON.stringify(v)?.slice(0, 80)}`);
      return v as string[];
    };
    const controls = names("controls");
    const gaze = names("gaze_controls");
    const k = controls.length;
    const numbers = (key: string, count: number): Float64Array => {
      const v = o[key];
      const flat = Array.isArray(v) ? (v.flat() as unknown[]) : null;
      if (flat === null || flat.length !== count) throw new SolverBasisError(`${key}: expected ${count} numbers, got ${flat === null ? typeof v : flat.length}`);
      const out = new Float64Array(count);
      for (let i = 0; i < count; i++) {
        const x = flat[i];
        if (typeof x !== "number" || !Number.isFinite(x)) throw new SolverBasisError(`${key}[${i}]: expected a finite number, got ${JSON.stringify(x)}`);
        out[i] = x;
      }
      return out;
    };
    const scalar = (key: string): number => {
      const x = o[key];
      if (typeof x !== "number" || !Number.isFinite(x) || x <= 0) throw new SolverBasisError(`${key}: expected a positive number, got ${JSON.stringify(x)}`);
      return x;
    };
    const angles = numbers("gaze_angles", 2);
    const g = o["gaze_gains"] === undefined ? Float64Array.from([1, 1]) : numbers("gaze_gains", 2);
    if (!((g[0] as number) > 0 && (g[1] as number) > 0)) throw new SolverBasisError(`gaze_gains: expected two positive numbers, got ${Array.from(g).join(", ")}`);
    const gains: [number, number] = [g[0] as number, g[1] as number];
    const p = N_MESH * 3;
    return new SolverBasis(
      controls, gaze,
      numbers("neutral", p), numbers("displacements", k * p), numbers("open_displacements", k * p),
      numbers("gaze_displacements", gaze.length * p), numbers("point_weights", p), numbers("pose_weights", N_MESH),
      numbers("eye_centers", 6), scalar("eye_radius"), [angles[0] as number, angles[1] as number], scalar("face_size"),
      typeof o["key"] === "string" ? o["key"] : "",
      gains,
    );
  }
}
