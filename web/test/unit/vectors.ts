import { readFileSync } from "node:fs";
import { fileURLToPath } from "node:url";
import type { RigData } from "../../src/RigData";

/** The Python reference values (`shiwa testvectors --out test/fixtures/vectors.json`). */
export interface Vectors {
  version: number;
  tolerance: { relative: number };
  blend: Array<{ n: number; order: number; v: number[]; r: number[] }>;
  rig: {
    vertexCount: number;
    rest: number[];
    muscles: Array<{ name: string; indices: number[]; displacement: number[] }>;
    wrinkles: Array<{
      name: string; drivers: Record<string, number>; indices: number[]; v: number[]; restOffset: number[];
      targetLo: number[]; targetHi: number[]; weight: number[]; normal: number[]; shift: number[];
      order: number; nS: number; orderT: number; nT: number;
    }>;
    skeleton: { names: string[]; parents: number[]; pivots: number[]; joints: number[]; weights: number[] };
    drives: Array<{ actuator: string; joint: string; axis: number[]; angle: number }>;
  };
  wrinkleDisplacement: Array<{ region: string; n_s: number; displacement: number[] }>;
  timeWeight: Array<{ region: string; n_t: number; order_t: number; t: number[]; r: number[] }>;
  regionActivation: Array<{ activations: Record<string, number>; t: Record<string, number> }>;
  frames: Array<{
    activations: Record<string, number>;
    n_s?: number | Record<string, number>;
    n_t?: number | Record<string, number>;
    head?: [number, number, number];
    morphed: number[];
    vertices: number[];
  }>;
  timeline?: Record<"demo" | "mixed", TimelineVectors>;
  /** the synthetic rig exported by shiwa.export.gltf, base64 */
  glb?: string;
  /** the same mesh with no morph targets and the head joint only */
  glbBare?: string;
  /** the synthetic rig with positions and morph deltas on the grid of normalised shorts, no viewer data */
  glbLean?: string;
  capture?: {
    csv: string;
    fps: number;
    times: number[];
    samples: Array<{ time: number; controls: Record<string, number>; head: [number, number, number] | null }>;
  };
  /** the One-Euro filter of tracked faces (shiwa.track.filter) on noisy steps, flat (n, channels) */
  oneEuro?: {
    cases: Array<{ minCutoff: number; beta: number; dCutoff: number; channels: number; dt: number[]; x: number[]; y: number[] }>;
  };
  captureJson?: {
    data: unknown;
    fps: number;
    times: number[];
    samples: Array<{ time: number; controls: Record<string, number>; head: [number, number, number] | null }>;
  };
  controls?: {
    map: Record<string, Record<string, number>>;
    examples: Array<{ controls: Record<string, number>; actuators: Record<string, number> }>;
  };
}

export interface TimelineVectors {
  timeline: unknown;
  samples: Array<{
    time: number;
    controls: Record<string, number>;
    n_s: number | Record<string, number> | null;
    n_t: number | Record<string, number> | null;
    head: [number, number, number] | null;
  }>;
}

export function loadVectors(): Vectors {
  const path = fileURLToPath(new URL("../fixtures/vectors.json", import.meta.url));
  return JSON.parse(readFileSync(path, "utf-8")) as Vectors;
}

/** The JSON rig as the viewer's typed-array RigData. */
export function rigFromVectors(v: Vectors): RigData {
  const r = v.rig;
  return {
    vertexCount: r.vertexCount,
    rest: Float64Array.from(r.rest),
    muscles: r.muscles.map((m) => ({ name: m.name, indices: Uint32Array.from(m.indices), displacement: Float64Array.from(m.displacement) })),
    wrinkles: r.wrinkles.map((w) => ({
      name: w.name,
      drivers: w.drivers,
      indices: Uint32Array.from(w.indices),
      v: Float64Array.from(w.v),
      restOffset: Float64Array.from(w.restOffset),
      targetLo: Float64Array.from(w.targetLo),
      targetHi: Float64Array.from(w.targetHi),
      weight: Float64Array.from(w.weight),
      normal: Float64Array.from(w.normal),
      shift: Float64Array.from(w.shift),
      order: w.order,
      nS: w.nS,
      orderT: w.orderT,
      nT: w.nT,
    })),
    skeleton: {
      names: r.skeleton.names,
      parents: r.skeleton.parents,
      pivots: Float64Array.from(r.skeleton.pivots),
      joints: Uint32Array.from(r.skeleton.joints),
      weights: Float64Array.from(r.skeleton.weights),
    },
    drives: r.drives.map((d) => ({ actuator: d.actuator, joint: d.joint, axis: [d.axis[0] ?? 0, d.axis[1] ?? 0, d.axis[2] ?? 0], angle: d.angle })),
  };
}

/**
 * Largest error relative to the reference's scale: |a - b| / max(|b|, floor), where the floor
 * (the largest |b| of the whole array times 1e-3) keeps values near zero from dividing by ~0.
 */
export function maxRelativeError(actual: ArrayLike<number>, expected: ArrayLike<number>): number {
  if (actual.length !== expected.length) throw new Error(`length ${actual.length} != ${expected.length}`);
  let scale = 0;
  for (let i = 0; i < expected.length; i++) scale = Math.max(scale, Math.abs(expected[i] as number));
  const floor = Math.max(scale * 1e-3, 1e-300);
  let worst = 0;
  for (let i = 0; i < expected.length; i++) {
    const a = actual[i] as number;
    const b = expected[i] as number;
    if (!Number.isFinite(a)) return Infinity;
    worst = Math.max(worst, Math.abs(a - b) / Math.max(Math.abs(b), floor));
  }
  return worst;
}
