import { Blend } from "./Blend";
import type { Floats, RegionValues, RigData, WrinkleData } from "./RigData";

/** Head rotation (yaw about +Y, pitch about +X, roll about +Z), radians. */
export type HeadPose = readonly [number, number, number];

/**
 * The CPU reference of the rig's run time, the same math as `RigRuntime.evaluate` in Python:
 * morph targets in the bind pose (muscles, then wrinkle regions weighted by R(t; n_t)), then
 * linear blend skinning. The GPU path (`WrinkleMaterial`, three.js morphs and skinning) must
 * agree with it; the unit tests check it against the Python test vectors.
 *
 * Scratch buffers are allocated once, so evaluating a frame allocates nothing.
 */
export class RigEvaluator {
  readonly rig: RigData;
  private readonly jointIndex: Map<string, number>;
  private readonly local: Float64Array; // (J, 9) row-major 3x3
  private readonly matrices: Float64Array; // (J, 12) row-major 3x4
  private readonly rot: Float64Array = new Float64Array(9);
  private readonly tmp: Float64Array = new Float64Array(9);
  private readonly scratchD: Float64Array;

  constructor(rig: RigData) {
    this.rig = rig;
    const J = rig.skeleton.names.length;
    this.jointIndex = new Map(rig.skeleton.names.map((n, i) => [n, i]));
    this.local = new Float64Array(J * 9);
    this.matrices = new Float64Array(J * 12);
    let kMax = 0;
    for (const w of rig.wrinkles) kMax = Math.max(kMax, w.indices.length);
    this.scratchD = new Float64Array(kMax * 3);
  }

  /** The region's time parameter t in [0, 1] (clip of the drivers' weighted sum). */
  static regionActivation(w: WrinkleData, activations: Readonly<Record<string, number>>): number {
    let t = 0;
    for (const m in w.drivers) {
      const a = activations[m];
      if (a !== undefined) t += (w.drivers[m] ?? 0) * a;
    }
    return Math.min(Math.max(t, 0), 1);
  }

  /** R(t; n_t) of eq. 6 with the region's time order. */
  static timeWeight(w: WrinkleData, t: number, nT: number = w.nT): number {
    return Blend.value(t, nT, w.orderT);
  }

  /**
   * D(n_s) of eq. 4-5 into `out` (k, 3): shift + weight * normal * ((1 - R) r_i1 + R r_j1 - rest).
   */
  static wrinkleDisplacement(w: WrinkleData, nS: number, out: Floats): Floats {
    const k = w.indices.length;
    for (let i = 0; i < k; i++) {
      const r = Blend.value(w.v[i], nS, w.order);
      const lo = w.targetLo[i];
      const radial = (lo + r * (w.targetHi[i] - lo) - w.restOffset[i]) * w.weight[i];
      for (let c = 0; c < 3; c++) out[3 * i + c] = w.normal[3 * i + c] * radial + w.shift[3 * i + c];
    }
    return out;
  }

  /** Step 1: vertices after the muscle and wrinkle morphs, bind pose, into `out` (V, 3). */
  morphed(activations: Readonly<Record<string, number>>, out: Floats, nS?: RegionValues, nT?: RegionValues): Floats {
    const rig = this.rig;
    out.set(rig.rest);
    for (const m of rig.muscles) {
      const a = activations[m.name] ?? 0;
      if (a === 0) continue;
      const idx = m.indices;
      for (let i = 0; i < idx.length; i++) {
        const o = 3 * idx[i];
        out[o] = out[o] + a * m.displacement[3 * i];
        out[o + 1] = out[o + 1] + a * m.displacement[3 * i + 1];
        out[o + 2] = out[o + 2] + a * m.displacement[3 * i + 2];
      }
    }
    for (const w of rig.wrinkles) {
      const t = RigEvaluator.regionActivation(w, activations);
      if (t <= 0) continue;
      const weight = RigEvaluator.timeWeight(w, t, RigEvaluator.pick(nT, w.name, w.nT));
      if (weight === 0) continue;
      const d = RigEvaluator.wrinkleDisplacement(w, RigEvaluator.pick(nS, w.name, w.nS), this.scratchD);
      const idx = w.indices;
      for (let i = 0; i < idx.length; i++) {
        const o = 3 * idx[i];
        for (let c = 0; c < 3; c++) out[o + c] = out[o + c] + weight * d[3 * i + c];
      }
    }
    return out;
  }

  /** The whole frame (morphs, then skinning) into `out` (V, 3). */
  evaluate(
    activations: Readonly<Record<string, number>>,
    out: Floats,
    options: { nS?: RegionValues; nT?: RegionValues; head?: HeadPose | null } = {},
  ): Floats {
    this.morphed(activations, out, options.nS, options.nT);
    this.jointMatrices(activations, options.head ?? null);
    return this.skin(out);
  }

  /** (J, 3x4) world-from-bind transforms `M_j = M_parent T(p_j) R_j T(-p_j)`; returns them. */
  jointMatrices(activations: Readonly<Record<string, number>>, head: HeadPose | null): Float64Array {
    const { skeleton, drives } = this.rig;
    const J = skeleton.names.length;
    const local = this.local;
    for (let j = 0; j < J; j++) local.set(IDENTITY3, 9 * j);
    for (const d of drives) {
      const a = activations[d.actuator] ?? 0;
      if (a === 0) continue;
      const j = this.jointIndex.get(d.joint);
      if (j === undefined) continue;
      axisAngle(d.axis[0], d.axis[1], d.axis[2], d.angle * a, this.rot);
      mul3(local, 9 * j, this.rot, 0, this.tmp);
      local.set(this.tmp, 9 * j);
    }
    if (head !== null) {
      const h = this.jointIndex.get("head");
      if (h !== undefined) {
        headRotation(head[0], head[1], head[2], this.rot, this.tmp);
        mul3(this.rot, 0, local, 9 * h, this.tmp);
        local.set(this.tmp, 9 * h);
      }
    }
    const M = this.matrices;
    const p = skeleton.pivots;
    for (let j = 0; j < J; j++) {
      const r = 9 * j;
      const o = 12 * j;
      const px = p[3 * j];
      const py = p[3 * j + 1];
      const pz = p[3 * j + 2];
      // m = [R | p - R p]
      for (let i = 0; i < 3; i++) {
        const a0 = local[r + 3 * i];
        const a1 = local[r + 3 * i + 1];
        const a2 = local[r + 3 * i + 2];
        M[o + 4 * i] = a0;
        M[o + 4 * i + 1] = a1;
        M[o + 4 * i + 2] = a2;
        M[o + 4 * i + 3] = (i === 0 ? px : i === 1 ? py : pz) - (a0 * px + a1 * py + a2 * pz);
      }
      const parent = skeleton.parents[j] ?? -1;
      if (parent >= 0) mul34(M, 12 * parent, M, o, this.tmp12, M, o);
    }
    return M;
  }

  private readonly tmp12: Float64Array = new Float64Array(12);

  /** Step 2, in place: linear blend skinning by the last `jointMatrices`. */
  skin(vertices: Floats): Floats {
    const { joints, weights } = this.rig.skeleton;
    const M = this.matrices;
    const V = this.rig.vertexCount;
    for (let v = 0; v < V; v++) {
      const x = vertices[3 * v];
      const y = vertices[3 * v + 1];
      const z = vertices[3 * v + 2];
      let ax = 0;
      let ay = 0;
      let az = 0;
      let moved = false;
      for (let k = 0; k < 4; k++) {
        const w = weights[4 * v + k];
        if (w === 0) continue;
        const o = 12 * joints[4 * v + k];
        if (!isIdentity34(M, o)) moved = true;
        ax += w * (M[o] * x + M[o + 1] * y + M[o + 2] * z + M[o + 3]);
        ay += w * (M[o + 4] * x + M[o + 5] * y + M[o + 6] * z + M[o + 7]);
        az += w * (M[o + 8] * x + M[o + 9] * y + M[o + 10] * z + M[o + 11]);
      }
      // As in Python: a vertex whose joints all rest keeps its morphed position exactly.
      if (!moved) continue;
      vertices[3 * v] = ax;
      vertices[3 * v + 1] = ay;
      vertices[3 * v + 2] = az;
    }
    return vertices;
  }

  /** The value of a per-region option for one region. */
  static pick(values: RegionValues, name: string, fallback: number): number {
    if (values === null || values === undefined) return fallback;
    if (typeof values === "number") return values;
    return values[name] ?? fallback;
  }
}

const IDENTITY3 = [1, 0, 0, 0, 1, 0, 0, 0, 1];

/** (3, 3) row-major rotation by `angle` about the unit axis (right-hand rule), into out. */
export function axisAngle(x: number, y: number, z: number, angle: number, out: Float64Array): Float64Array {
  const c = Math.cos(angle);
  const s = Math.sin(angle);
  const C = 1 - c;
  out[0] = c + x * x * C;
  out[1] = x * y * C - z * s;
  out[2] = x * z * C + y * s;
  out[3] = y * x * C + z * s;
  out[4] = c + y * y * C;
  out[5] = y * z * C - x * s;
  out[6] = z * x * C - y * s;
  out[7] = z * y * C + x * s;
  out[8] = c + z * z * C;
  return out;
}

const _ry = new Float64Array(9);
const _rx = new Float64Array(9);
const _rz = new Float64Array(9);
const _rxz = new Float64Array(9);

/** R = Ry(yaw) Rx(pitch) Rz(roll) into out (`tmp` is scratch). */
export function headRotation(yaw: number, pitch: number, roll: number, out: Float64Array, _tmp: Float64Array): Float64Array {
  axisAngle(0, 1, 0, yaw, _ry);
  axisAngle(1, 0, 0, pitch, _rx);
  axisAngle(0, 0, 1, roll, _rz);
  mul3(_rx, 0, _rz, 0, _rxz);
  mul3(_ry, 0, _rxz, 0, out);
  return out;
}

/** out = A[a:a+9] @ B[b:b+9] (3x3 row-major); out must not alias A or B. */
function mul3(A: Float64Array, a: number, B: Float64Array, b: number, out: Float64Array): void {
  for (let i = 0; i < 3; i++) {
    for (let j = 0; j < 3; j++) {
      out[3 * i + j] =
        A[a + 3 * i] * B[b + j] + A[a + 3 * i + 1] * B[b + 3 + j] + A[a + 3 * i + 2] * B[b + 6 + j];
    }
  }
}

/** out[o:o+12] = A[a:a+12] @ B[b:b+12] as affine 3x4 (row-major); `tmp` avoids aliasing. */
function mul34(A: Float64Array, a: number, B: Float64Array, b: number, tmp: Float64Array, out: Float64Array, o: number): void {
  for (let i = 0; i < 3; i++) {
    const r0 = A[a + 4 * i];
    const r1 = A[a + 4 * i + 1];
    const r2 = A[a + 4 * i + 2];
    for (let j = 0; j < 4; j++) {
      tmp[4 * i + j] = r0 * B[b + j] + r1 * B[b + 4 + j] + r2 * B[b + 8 + j] + (j === 3 ? A[a + 4 * i + 3] : 0);
    }
  }
  out.set(tmp, o);
}

function isIdentity34(M: Float64Array, o: number): boolean {
  return (
    M[o] === 1 && M[o + 1] === 0 && M[o + 2] === 0 && M[o + 3] === 0 &&
    M[o + 4] === 0 && M[o + 5] === 1 && M[o + 6] === 0 && M[o + 7] === 0 &&
    M[o + 8] === 0 && M[o + 9] === 0 && M[o + 10] === 1 && M[o + 11] === 0
  );
}
