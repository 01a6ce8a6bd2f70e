import { BufferAttribute, type BufferGeometry, type Material, type WebGLProgramParametersWithUniforms } from "three";
import type { WrinkleData } from "./RigData";

/** Where a region's displacement is computed. */
export type WrinkleMode = "shader" | "morph" | "off";

/**
 * The homotopy wrinkles on the GPU (eq. 4-6): each vertex carries up to two region slots
 * (region index, v, and the radial terms), the shader computes
 * `R(t; n_t) * (shift + normal * (A + R(v; n_s) * B))` per slot, with
 * `A = weight (r_i1 - rest_offset)` and `B = weight (r_j1 - r_i1)`, so n_s and n_t stay live.
 * The displacement is added after three.js's morph targets (the muscles) and before skinning:
 * glTF's order, the same as `RigRuntime.evaluate`.
 *
 * Shading normals follow the wrinkles: the fragment shader adds to the smooth normal the
 * difference between the face normals of the surface with and without the wrinkle
 * displacement (from screen derivatives of the view position), so furrows shade although
 * NORMAL is the rest normal. (Only the wrinkles: applied to the broad muscle morphs the same
 * per-triangle term shows the mesh's facets.)
 */
export class WrinkleMaterial {
  static readonly SLOTS = 2;
  readonly regionCount: number;
  /** per region, set every frame: R(t; n_t) */
  readonly timeWeight: Float32Array;
  /** per region: n_s of eq. 5 and its order k */
  readonly nS: Float32Array;
  readonly order: Float32Array;
  /** vertices dropped because they were in more than two regions (should be 0) */
  readonly overfull: number;
  private readonly uniforms: {
    shiwaTimeWeight: { value: Float32Array };
    shiwaNs: { value: Float32Array };
    shiwaOrder: { value: Float32Array };
    shiwaWrinkles: { value: number };
  };

  constructor(geometry: BufferGeometry, regions: readonly WrinkleData[]) {
    const n = regions.length;
    this.regionCount = n;
    this.timeWeight = new Float32Array(Math.max(n, 1));
    this.nS = Float32Array.from(regions.map((r) => r.nS));
    this.order = Float32Array.from(regions.map((r) => r.order));
    if (n === 0) {
      this.nS = new Float32Array(1);
      this.order = Float32Array.of(2);
    }
    this.uniforms = {
      shiwaTimeWeight: { value: this.timeWeight },
      shiwaNs: { value: this.nS },
      shiwaOrder: { value: this.order },
      shiwaWrinkles: { value: 1 },
    };
    this.overfull = WrinkleMaterial.packAttributes(geometry, regions);
  }

  set enabled(on: boolean) {
    this.uniforms.shiwaWrinkles.value = on ? 1 : 0;
  }

  get enabled(): boolean {
    return this.uniforms.shiwaWrinkles.value === 1;
  }


  /** Writes the per-vertex slot attributes; returns how many region memberships did not fit. */
  static packAttributes(geometry: BufferGeometry, regions: readonly WrinkleData[]): number {
    const count = geometry.getAttribute("position").count;
    const slot = [new Float32Array(count * 4), new Float32Array(count * 4)];
    const normal = [new Float32Array(count * 3), new Float32Array(count * 3)];
    const shift = [new Float32Array(count * 3), new Float32Array(count * 3)];
    const used = new Uint8Array(count);
    for (const s of slot) for (let i = 0; i < count; i++) s[4 * i] = -1;
    let overfull = 0;
    regions.forEach((w, r) => {
      for (let i = 0; i < w.indices.length; i++) {
        const vtx = w.indices[i] as number;
        const k = used[vtx] as number;
        if (k >= WrinkleMaterial.SLOTS || vtx >= count) {
          overfull++;
          continue;
        }
        used[vtx] = k + 1;
        const s = slot[k] as Float32Array;
        const lo = w.targetLo[i] as number;
        const wt = w.weight[i] as number;
        s[4 * vtx] = r;
        s[4 * vtx + 1] = w.v[i] as number;
        s[4 * vtx + 2] = wt * (lo - (w.restOffset[i] as number));
        s[4 * vtx + 3] = wt * ((w.targetHi[i] as number) - lo);
        for (let c = 0; c < 3; c++) {
          (normal[k] as Float32Array)[3 * vtx + c] = w.normal[3 * i + c] as number;
          (shift[k] as Float32Array)[3 * vtx + c] = w.shift[3 * i + c] as number;
        }
      }
    });
    for (let k = 0; k < WrinkleMaterial.SLOTS; k++) {
      geometry.setAttribute(`shiwaSlot${k}`, new BufferAttribute(slot[k] as Float32Array, 4));
      geometry.setAttribute(`shiwaNormal${k}`, new BufferAttribute(normal[k] as Float32Array, 3));
      geometry.setAttribute(`shiwaShift${k}`, new BufferAttribute(shift[k] as Float32Array, 3));
    }
    return overfull;
  }

  /** Give `to` (another primitive over the same vertices) the slot attributes of `from`. */
  static shareAttributes(from: BufferGeometry, to: BufferGeometry): void {
    for (let k = 0; k < WrinkleMaterial.SLOTS; k++) {
      for (const name of [`shiwaSlot${k}`, `shiwaNormal${k}`, `shiwaShift${k}`]) {
        const a = from.getAttribute(name);
        if (a !== undefined) to.setAttribute(name, a);
      }
    }
  }

  /** Patch a MeshStandardMaterial / MeshPhysicalMaterial (skinned, with morph targets). */
  apply(material: Material): void {
    const n = Math.max(this.regionCount, 1);
    const uniforms = this.uniforms;
    material.onBeforeCompile = (shader: WebGLProgramParametersWithUniforms) => {
      Object.assign(shader.uniforms, uniforms);
      shader.vertexShader = shader.vertexShader
        .replace("#include <skinning_pars_vertex>", `#include <skinning_pars_vertex>\n#define SHIWA_REGIONS ${n}\n${VERTEX_PARS}`)
        .replace("#include <morphtarget_vertex>", `#include <morphtarget_vertex>\n${VERTEX_DISPLACE}`)
        .replace("#include <skinning_vertex>", `#include <skinning_vertex>\n${VERTEX_SKIN_DELTA}`)
        .replace("#include <project_vertex>", `#include <project_vertex>\n\tvShiwaDelta = (modelViewMatrix * vec4(shiwaDelta, 0.0)).xyz;`);
      shader.fragmentShader = shader.fragmentShader
        .replace("#include <common>", "#include <common>\nvarying vec3 vShiwaDelta;")
        .replace("#include <normal_fragment_begin>", `#include <normal_fragment_begin>\n${FRAGMENT_NORMAL}`);
    };
    material.customProgramCacheKey = () => `shiwa-wrinkles-${n}`;
    material.needsUpdate = true;
  }
}

const VERTEX_PARS = /* glsl */ `
attribute vec4 shiwaSlot0;
attribute vec4 shiwaSlot1;
attribute vec3 shiwaNormal0;
attribute vec3 shiwaNormal1;
attribute vec3 shiwaShift0;
attribute vec3 shiwaShift1;
uniform float shiwaTimeWeight[SHIWA_REGIONS];
uniform float shiwaNs[SHIWA_REGIONS];
uniform float shiwaOrder[SHIWA_REGIONS];
uniform float shiwaWrinkles;
varying vec3 vShiwaDelta;

// R_k(v; n) = a v^k / (a v^k + (1 - v)^k), a = 1 + n (eq. 7 for k = 1, eq. 8 for k = 2)
float shiwaBlend(float v, float n, float k) {
	float a = 1.0 + n;
	if (a <= 0.0) return v >= 1.0 ? 1.0 : 0.0;
	float p = 1.0;
	float q = 1.0;
	for (int i = 0; i < 8; i++) {
		if (float(i) >= k) break;
		p *= v;
		q *= 1.0 - v;
	}
	return a * p / (a * p + q);
}

// One region slot: R(t; n_t) * D(n_s) (eq. 6 with eq. 4-5)
vec3 shiwaSlot(vec4 s, vec3 nrm, vec3 sh) {
	if (s.x < 0.0) return vec3(0.0);
	int r = int(s.x + 0.5);
	float w = shiwaTimeWeight[r];
	if (w == 0.0) return vec3(0.0);
	float R = shiwaBlend(s.y, shiwaNs[r], shiwaOrder[r]);
	return w * (sh + nrm * (s.z + R * s.w));
}
`;

const VERTEX_DISPLACE = /* glsl */ `
	vec3 shiwaDelta = shiwaWrinkles * (shiwaSlot(shiwaSlot0, shiwaNormal0, shiwaShift0) + shiwaSlot(shiwaSlot1, shiwaNormal1, shiwaShift1));
	transformed += shiwaDelta;
`;

// The delta as a direction through the same skinning, for the shading below.
const VERTEX_SKIN_DELTA = /* glsl */ `
#ifdef USE_SKINNING
	{
		vec4 d = bindMatrix * vec4(shiwaDelta, 0.0);
		vec4 s = boneMatX * d * skinWeight.x + boneMatY * d * skinWeight.y + boneMatZ * d * skinWeight.z + boneMatW * d * skinWeight.w;
		shiwaDelta = (bindMatrixInverse * s).xyz;
	}
#endif
`;

// normal += n_face(with wrinkles) - n_face(without): the wrinkles' own tilt of the surface.
const FRAGMENT_NORMAL = /* glsl */ `
#ifndef FLAT_SHADED
	{
		vec3 p1 = vViewPosition;
		vec3 p0 = vViewPosition + vShiwaDelta;
		vec3 c1 = cross(dFdx(p1), dFdy(p1));
		vec3 c0 = cross(dFdx(p0), dFdy(p0));
		float l1 = length(c1);
		float l0 = length(c0);
		if (l1 > 0.0 && l0 > 0.0) normal = normalize(normal + c1 / l1 - c0 / l0);
	}
#endif
`;
