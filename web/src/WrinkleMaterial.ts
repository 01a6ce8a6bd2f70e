import { BufferAttribute, type BufferGeometry, type Material, type Texture, type WebGLProgramParametersWithUniforms } from "three";
import type { WrinkleData } from "./RigData";
import type { WrinkleMapSet } from "./RigLoader";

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
 *
 * With wrinkle maps (each region's fold at weight 1 baked per texel: docs/export.md) the
 * fragment shader shades the folds from them instead, at the texture's resolution: each map's
 * factor is the sum over its regions of `R(t; n_t) * mask`, the maps' slopes `n.xy / n.z` add
 * by those factors (the normal of the weighted sum of the folds' heights) and tilt the normal
 * in the tangent frame of the UVs (T along dP/dU, B = N x T, as the maps were baked).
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
  } & Record<string, { value: unknown }>;
  /** the wrinkle maps shading the folds, or null (the screen-derivative normals) */
  readonly maps: WrinkleMapSet | null;
  /** per region, the n_s its map was baked at */
  private readonly mapNs: Float32Array;

  constructor(geometry: BufferGeometry, regions: readonly WrinkleData[], maps: WrinkleMapSet | null = null) {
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
    this.maps = maps !== null && maps.slots.length > 0 && n > 0 ? maps : null;
    this.mapNs = Float32Array.from(this.nS);
    this.maps?.slots.forEach((s) => (this.mapNs[s.region] = s.nS));
    this.uniforms["shiwaUseMaps"] = { value: this.maps === null ? 0 : 1 };
    this.maps?.normals.forEach((t: Texture, k) => (this.uniforms[`shiwaNormalMap${k}`] = { value: t }));
    this.maps?.masks.forEach((t: Texture, k) => (this.uniforms[`shiwaMaskMap${k}`] = { value: t }));
    this.overfull = WrinkleMaterial.packAttributes(geometry, regions);
  }

  set enabled(on: boolean) {
    this.uniforms.shiwaWrinkles.value = on ? 1 : 0;
  }

  get enabled(): boolean {
    return this.uniforms.shiwaWrinkles.value === 1;
  }

  /** Whether the folds shade from the maps: they hold each region's fold at the n_s it was
   * baked at, so once a region's n_s is moved live the screen-derivative normals take over. */
  get mapsOn(): boolean {
    return this.uniforms["shiwaUseMaps"]?.value === 1;
  }

  /** Call after changing `nS`: the maps stay on while every region keeps its baked n_s. */
  syncMaps(): void {
    let same = this.maps !== null;
    for (let r = 0; same && r < this.regionCount; r++) same = Math.abs((this.nS[r] as number) - (this.mapNs[r] as number)) < 1e-6;
    (this.uniforms["shiwaUseMaps"] as { value: number }).value = same ? 1 : 0;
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
      const maps = this.maps;
      if (maps !== null) {
        shader.vertexShader = shader.vertexShader
          .replace("#include <project_vertex>", "#include <project_vertex>\n\tvShiwaUv = uv;")
          .replace("varying vec3 vShiwaDelta;", "varying vec3 vShiwaDelta;\nvarying vec2 vShiwaUv;");
      }
      shader.fragmentShader = shader.fragmentShader
        .replace("#include <common>", `#include <common>\nvarying vec3 vShiwaDelta;\n${maps === null ? "" : WrinkleMaterial.mapPars(n, maps)}`)
        .replace("#include <normal_fragment_begin>", `#include <normal_fragment_begin>\n${maps === null ? FRAGMENT_NORMAL
          : `if (shiwaUseMaps > 0.5) {\n${WrinkleMaterial.mapNormal(maps)}\n} else {\n${FRAGMENT_NORMAL}\n}`}`);
    };
    const key = this.maps === null ? "" : `-maps-${this.maps.slots.map((s) => `${s.region}.${s.normal}.${s.mask}.${s.channel}`).join("_")}`;
    material.customProgramCacheKey = () => `shiwa-wrinkles-${n}${key}`;
    material.needsUpdate = true;
  }

  /** Fragment declarations of the map path: the textures, the time weights, the UV varying. */
  static mapPars(regions: number, maps: WrinkleMapSet): string {
    const lines = ["varying vec2 vShiwaUv;", "uniform float shiwaWrinkles;", "uniform float shiwaUseMaps;", `uniform float shiwaTimeWeight[${regions}];`];
    maps.normals.forEach((_, k) => lines.push(`uniform sampler2D shiwaNormalMap${k};`));
    maps.masks.forEach((_, k) => lines.push(`uniform sampler2D shiwaMaskMap${k};`));
    return lines.join("\n");
  }

  /** The map path's normal: per map the factor sum(R(t; n_t) * mask) over its regions, the
   * slopes n.xy / n.z added by those factors, then tilted in the UVs' tangent frame. */
  static mapNormal(maps: WrinkleMapSet): string {
    const c = "rgba";
    const lines = ["#ifndef FLAT_SHADED", "\tif (shiwaWrinkles > 0.0) {"];
    maps.masks.forEach((_, k) => lines.push(`\t\tvec4 shiwaM${k} = texture2D(shiwaMaskMap${k}, vShiwaUv);`));
    maps.normals.forEach((_, k) => lines.push(`\t\tfloat shiwaF${k} = 0.0;`));
    for (const s of maps.slots) lines.push(`\t\tshiwaF${s.normal} += shiwaTimeWeight[${s.region}] * shiwaM${s.mask}.${c[s.channel]};`);
    lines.push("\t\tvec2 shiwaS = vec2(0.0);");
    maps.normals.forEach((_, k) => lines.push(
      `\t\tif (shiwaF${k} > 0.0) { vec3 m = texture2D(shiwaNormalMap${k}, vShiwaUv).xyz * 2.0 - 1.0; shiwaS += shiwaF${k} * m.xy / max(m.z, 0.2); }`));
    lines.push(MAP_TILT, "\t}", "#endif");
    return lines.join("\n");
  }
}

// normal = normalize(N + s.x T + s.y B): the folds' summed slopes in the tangent frame of the
// UVs, as the maps were baked: T along dP/dU (from screen derivatives of the position and the
// UVs) made perpendicular to N, B = N x T.
const MAP_TILT = /* glsl */ `
		if (shiwaS.x != 0.0 || shiwaS.y != 0.0) {
			vec3 q0 = dFdx(-vViewPosition);
			vec3 q1 = dFdy(-vViewPosition);
			vec2 st0 = dFdx(vShiwaUv);
			vec2 st1 = dFdy(vShiwaUv);
			float det = st0.x * st1.y - st1.x * st0.y;
			vec3 N = normal;
			vec3 T = (q0 * st1.y - q1 * st0.y) * sign(det);
			T -= N * dot(N, T);
			float lt = length(T);
			if (det != 0.0 && lt > 0.0) {
				T /= lt;
				normal = normalize(N + shiwaS.x * T + shiwaS.y * cross(N, T));
			}
		}`;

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
