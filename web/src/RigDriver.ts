import { Vector3, type Bone, type Mesh, type SkinnedMesh } from "three";
import { Blend } from "./Blend";
import { ControlMap } from "./ControlMap";
import type { RigAsset } from "./RigLoader";
import { WrinkleMaterial, type WrinkleMode } from "./WrinkleMaterial";

const _headQ = new Float64Array(4);
const _q = new Float64Array(4);

/** out[o..o+4] = l[i..i+4] * r[j..j+4], Hamilton product of (x, y, z, w) quaternions (out may
 * alias l or r). Arrays and offsets only: no numbers are passed, so none are boxed. */
function mulQuat(l: Float64Array, i: number, r: Float64Array, j: number, out: Float64Array, o: number): void {
  const lx = l[i] as number, ly = l[i + 1] as number, lz = l[i + 2] as number, lw = l[i + 3] as number;
  const rx = r[j] as number, ry = r[j + 1] as number, rz = r[j + 2] as number, rw = r[j + 3] as number;
  out[o] = lx * rw + lw * rx + ly * rz - lz * ry;
  out[o + 1] = ly * rw + lw * ry + lz * rx - lx * rz;
  out[o + 2] = lz * rw + lw * rz + lx * ry - ly * rx;
  out[o + 3] = lw * rw - lx * rx - ly * ry - lz * rz;
}

/** What one frame asks of the rig. */
export interface FrameInput {
  /** control values aligned with `ControlMap.names` (muscles, AUs, ARKit names, presets) */
  controls: Float64Array;
  /** per region n_s (eq. 5) and n_t (eq. 6), indexed like the rig's wrinkles */
  nS: Float64Array;
  nT: Float64Array;
  mode: WrinkleMode;
  /** yaw, pitch, roll radians, or null */
  head: readonly [number, number, number] | null;
}

/**
 * The per-frame update of a loaded rig: controls -> actuators (the exported linear map, summed
 * then clipped), muscles -> morph target influences, wrinkle regions -> time weights
 * R(t; n_t) (uniforms of `WrinkleMaterial`, or the wrinkle morph targets' influences when the
 * shader path is off), drives -> bone rotations. Allocates nothing per frame.
 */
export class RigDriver {
  readonly asset: RigAsset;
  readonly controlMap: ControlMap;
  readonly wrinkles: WrinkleMaterial | null;
  /** morph index per muscle (-1 if missing) and the actuator it follows */
  private readonly muscleTarget: Int32Array;
  private readonly muscleActuator: Int32Array;
  /** per region: its morph index, driver actuator indices and weights */
  private readonly regionTarget: Int32Array;
  private readonly regionDrivers: Array<{ index: Int32Array; weight: Float64Array }>;
  private readonly regionOrderT: Int32Array;
  /** per region: t and R(t; n_t) of the last update */
  readonly regionT: Float64Array;
  readonly regionWeight: Float64Array;
  private readonly bones: Bone[];
  /** (J, 4) rest and current bone quaternions (x, y, z, w) */
  private readonly rest: Float64Array;
  private readonly pose: Float64Array;
  private readonly headBone: number;
  private readonly drives: Array<{ actuator: number; bone: number; axis: Vector3; angle: number }>;

  constructor(asset: RigAsset, options: { gpuWrinkles?: boolean; wrinkleMaps?: boolean } = {}) {
    this.asset = asset;
    const ext = asset.extension;
    const actuators = ext.actuators;
    this.controlMap = new ControlMap(actuators, ext.controls);
    const actuatorIndex = new Map(actuators.map((a, i) => [a, i]));
    const rig = asset.rig;
    this.muscleTarget = Int32Array.from(rig.muscles.map((m) => asset.targets.get(m.name) ?? -1));
    this.muscleActuator = Int32Array.from(rig.muscles.map((m) => actuatorIndex.get(m.name) ?? -1));
    this.regionTarget = Int32Array.from(rig.wrinkles.map((w) => asset.targets.get(`wrinkle_${w.name}`) ?? -1));
    this.regionDrivers = rig.wrinkles.map((w) => {
      const entries = Object.entries(w.drivers).filter(([m]) => actuatorIndex.has(m));
      return { index: Int32Array.from(entries.map(([m]) => actuatorIndex.get(m) ?? 0)), weight: Float64Array.from(entries.map(([, c]) => c)) };
    });
    this.regionOrderT = Int32Array.from(rig.wrinkles.map((w) => w.orderT));
    this.regionT = new Float64Array(rig.wrinkles.length);
    this.regionWeight = new Float64Array(rig.wrinkles.length);
    const gpu = (options.gpuWrinkles ?? true) && asset.perVertexWrinkles;
    this.wrinkles = gpu ? new WrinkleMaterial(asset.mesh.geometry, rig.wrinkles, (options.wrinkleMaps ?? true) ? asset.wrinkleMaps : null) : null;
    if (this.wrinkles !== null) {
      for (const mesh of asset.meshes) {
        if (mesh !== asset.mesh) WrinkleMaterial.shareAttributes(asset.mesh.geometry, mesh.geometry);
        const materials = Array.isArray(mesh.material) ? mesh.material : [mesh.material];
        for (const m of materials) this.wrinkles.apply(m);
      }
    }
    const skinned = asset.mesh as SkinnedMesh;
    this.bones = skinned.isSkinnedMesh ? skinned.skeleton.bones : [];
    this.rest = Float64Array.from(this.bones.flatMap((b) => [b.quaternion.x, b.quaternion.y, b.quaternion.z, b.quaternion.w]));
    this.pose = Float64Array.from(this.rest);
    const boneIndex = new Map(this.bones.map((b, i) => [b.name, i]));
    this.headBone = boneIndex.get("head") ?? -1;
    this.drives = ext.drives
      .filter((d) => boneIndex.has(d.joint) && actuatorIndex.has(d.actuator))
      .map((d) => ({ actuator: actuatorIndex.get(d.actuator) ?? 0, bone: boneIndex.get(d.joint) ?? 0, axis: new Vector3(...d.axis).normalize(), angle: d.angle }));
  }

  /** n_s / n_t arrays at each region's defaults (a place for the panel to write into). */
  defaultShape(): { nS: Float64Array; nT: Float64Array } {
    const w = this.asset.rig.wrinkles;
    return { nS: Float64Array.from(w.map((r) => r.nS)), nT: Float64Array.from(w.map((r) => r.nT)) };
  }

  update(frame: FrameInput): void {
    const act = this.controlMap.resolveValues(frame.controls);
    const influences = (this.asset.mesh as Mesh).morphTargetInfluences;
    if (influences !== undefined) {
      for (let m = 0; m < this.muscleTarget.length; m++) {
        const target = this.muscleTarget[m] as number;
        const a = this.muscleActuator[m] as number;
        if (target >= 0) influences[target] = a >= 0 ? (act[a] as number) : 0;
      }
    }
    const gpu = this.wrinkles;
    const shaderOn = gpu !== null && frame.mode === "shader";
    for (let r = 0; r < this.regionT.length; r++) {
      const d = this.regionDrivers[r];
      let t = 0;
      if (d !== undefined) for (let k = 0; k < d.index.length; k++) t += (d.weight[k] as number) * (act[d.index[k] as number] as number);
      t = Math.min(Math.max(t, 0), 1);
      const nT = frame.nT[r] as number;
      const w = frame.mode === "off" ? 0 : Blend.value(t, nT >= -1 ? nT : -1, this.regionOrderT[r] as number);
      this.regionT[r] = t;
      this.regionWeight[r] = w;
      if (gpu !== null) {
        gpu.timeWeight[r] = shaderOn ? w : 0;
        gpu.nS[r] = Math.max(frame.nS[r] as number, -1);
      }
      const target = this.regionTarget[r] as number;
      // The shader path replaces the baked wrinkle morph: never apply both.
      if (influences !== undefined && target >= 0) influences[target] = shaderOn ? 0 : w;
    }
    if (gpu !== null) {
      gpu.enabled = shaderOn;
      gpu.syncMaps();
    }
    // the other primitives of the face (one per material) take the same weights
    if (influences !== undefined) {
      for (let p = 1; p < this.asset.meshes.length; p++) {
        const other = (this.asset.meshes[p] as Mesh).morphTargetInfluences;
        if (other !== undefined) for (let k = 0; k < influences.length && k < other.length; k++) other[k] = influences[k] as number;
      }
    }
    // Rotations are composed in a flat (J, 4) array of quaternions (x, y, z, w), then set on a
    // bone only when they changed (each change of a bone's quaternion also updates its Euler).
    const pose = this.pose;
    pose.set(this.rest);
    for (let k = 0; k < this.drives.length; k++) {
      const d = this.drives[k] as { actuator: number; bone: number; axis: Vector3; angle: number };
      const a = act[d.actuator] as number;
      if (a === 0) continue;
      // rot_j = rot_j @ R(axis, angle * a): right-multiplied, as RigRuntime.local_rotations
      const half = 0.5 * d.angle * a;
      const sn = Math.sin(half);
      _q[0] = d.axis.x * sn;
      _q[1] = d.axis.y * sn;
      _q[2] = d.axis.z * sn;
      _q[3] = Math.cos(half);
      mulQuat(pose, 4 * d.bone, _q, 0, pose, 4 * d.bone);
    }
    if (frame.head !== null && this.headBone >= 0) {
      // R = Ry(yaw) Rx(pitch) Rz(roll), premultiplied on the head joint
      const o = 4 * this.headBone;
      const ry = 0.5 * frame.head[0];
      const rx = 0.5 * frame.head[1];
      const rz = 0.5 * frame.head[2];
      const h = _headQ;
      h[0] = 0; h[1] = Math.sin(ry); h[2] = 0; h[3] = Math.cos(ry);
      _q[0] = Math.sin(rx); _q[1] = 0; _q[2] = 0; _q[3] = Math.cos(rx);
      mulQuat(h, 0, _q, 0, h, 0);
      _q[0] = 0; _q[1] = 0; _q[2] = Math.sin(rz); _q[3] = Math.cos(rz);
      mulQuat(h, 0, _q, 0, h, 0);
      mulQuat(h, 0, pose, o, pose, o);
    }
    for (let b = 0; b < this.bones.length; b++) {
      const q = (this.bones[b] as Bone).quaternion;
      const x = pose[4 * b] as number;
      const y = pose[4 * b + 1] as number;
      const z = pose[4 * b + 2] as number;
      const w = pose[4 * b + 3] as number;
      if (q.x !== x || q.y !== y || q.z !== z || q.w !== w) q.set(x, y, z, w);
    }
  }
}
