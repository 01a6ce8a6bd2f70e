/**
 * The rig's run-time data in the viewer (mirrors `shiwa.runtime.fields.RigRuntime`).
 * Arrays are flat and row-major: a (k, 3) field is a length-3k array. Units are metres,
 * the frame is glTF's (+Y up, the face looks toward +Z).
 */
export type Floats = Float32Array | Float64Array;
export type Indices = Uint32Array | Int32Array;

/** A muscle's displacement at activation 1 on the vertices it moves. */
export interface MuscleData {
  name: string;
  indices: Indices;
  /** (k, 3) metres */
  displacement: Floats;
}

/** A wrinkle region (`WrinkleField`): the per-vertex data of eq. 4-6. */
export interface WrinkleData {
  name: string;
  /** muscle -> weight; the region's t = clip(sum w_m a_m, 0, 1) */
  drivers: Record<string, number>;
  indices: Indices;
  /** (k,) chart fraction between contour i and i + 1 */
  v: Floats;
  /** (k,) radial offset at rest, m */
  restOffset: Floats;
  /** (k,) r_i1 and r_j1: radial offsets at the target, m */
  targetLo: Floats;
  targetHi: Floats;
  /** (k,) falloff weight in [0, 1] */
  weight: Floats;
  /** (k, 3) unit directions of the radial offsets */
  normal: Floats;
  /** (k, 3) axis-linear part, already multiplied by weight, m */
  shift: Floats;
  order: number;
  nS: number;
  orderT: number;
  nT: number;
}

export interface SkeletonData {
  names: string[];
  /** parent index, -1 for the root */
  parents: number[];
  /** (J, 3) rest positions, m */
  pivots: Floats;
  /** (V, 4) joint indices and weights (rows sum to 1) */
  joints: Indices;
  weights: Floats;
}

export interface DriveData {
  actuator: string;
  joint: string;
  /** unit axis in the rig frame */
  axis: [number, number, number];
  /** radians at activation 1 */
  angle: number;
}

export interface RigData {
  vertexCount: number;
  /** (V, 3) rest positions, m */
  rest: Floats;
  muscles: MuscleData[];
  wrinkles: WrinkleData[];
  skeleton: SkeletonData;
  drives: DriveData[];
}

/** Per-region value: one number for all regions, or region name -> value (others: default). */
export type RegionValues = number | Record<string, number> | null | undefined;
