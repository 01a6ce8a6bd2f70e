import type { BufferAttribute, Group, Object3D, SkinnedMesh, Mesh, AnimationClip, Texture } from "three";
import { GLTFLoader, type GLTF } from "three/addons/loaders/GLTFLoader.js";
import { MeshoptDecoder } from "three/addons/libs/meshopt_decoder.module.js";
import type { DriveData, Floats, MuscleData, RigData, WrinkleData } from "./RigData";

/** The `SHIWA_rig` root extension of a .glb exported by shiwa (docs/export.md). */
export interface ShiwaRigExtension {
  version: number;
  actuators: string[];
  controls: Record<string, Record<string, number>>;
  presets: string[];
  muscles: Array<{ name: string; target: number }>;
  wrinkles: Array<{
    name: string;
    target: number;
    drivers: Record<string, number>;
    order: number;
    n_s: number;
    order_t: number;
    n_t: number;
    accessors?: Partial<Record<"indices" | "v" | "rest_offset" | "target_lo" | "target_hi" | "weight" | "normal" | "shift", number>>;
  }>;
  drives: DriveData[];
  joints: Array<{ name: string; parent: string | null; pivot: [number, number, number]; node?: number }>;
  /** optional: named landmarks of the rest mesh, metres (rig frame) */
  landmarks?: Record<string, [number, number, number]>;
  /** the vertex list's layout; `grid` when positions are normalised shorts: metres = offset + scale * value */
  vertices?: { grid?: { offset: [number, number, number]; scale: number } };
  /** optional: the wrinkle maps (docs/export.md, "Wrinkle maps"): texture indices of this file */
  wrinkleMaps?: {
    size: number;
    texCoord: number;
    normals: number[];
    masks: number[];
    regions: Array<{ region: string; target: number | null; normal: number; mask: [number, number]; drivers: Record<string, number>; n_s: number }>;
  };
}

/** The wrinkle maps as textures: each region's normal map and its mask channel. */
export interface WrinkleMapSet {
  normals: Texture[];
  masks: Texture[];
  /** per region of the rig (its index in `rig.wrinkles`): which normal map, mask texture and channel */
  slots: Array<{ region: number; normal: number; mask: number; channel: number; nS: number }>;
}

/** A loaded rig: the three.js scene plus the run-time data the viewer evaluates. */
export interface RigAsset {
  gltf: GLTF;
  scene: Group;
  /** the face's first primitive (the morph targets are looked up on it) */
  mesh: SkinnedMesh | Mesh;
  /** every primitive of the face (one per material), `mesh` first; they share one vertex list */
  meshes: Array<SkinnedMesh | Mesh>;
  extension: ShiwaRigExtension;
  rig: RigData;
  /** morph target index of each muscle / wrinkle region, by name */
  targets: Map<string, number>;
  /** whether every region carries its per-vertex data (live n_s on the GPU) */
  perVertexWrinkles: boolean;
  /** the wrinkle maps, when the file has them */
  wrinkleMaps: WrinkleMapSet | null;
  animations: AnimationClip[];
}

/** The error for a file that is not a shiwa rig: says what was expected and what came. */
export class RigFormatError extends Error {
  override name = "RigFormatError";
}

/** Loads .glb files exported by `shiwa export` / `shiwa serve` into a `RigAsset`. */
export class RigLoader {
  private readonly loader = new GLTFLoader().setMeshoptDecoder(MeshoptDecoder); // files written with --compress

  async load(url: string): Promise<RigAsset> {
    const response = await fetch(url);
    if (!response.ok) throw new RigFormatError(`expected a .glb at ${url}, got HTTP ${response.status}`);
    return this.parse(await response.arrayBuffer());
  }

  async parse(data: ArrayBuffer): Promise<RigAsset> {
    const magic = data.byteLength >= 4 ? new DataView(data).getUint32(0, true) : 0;
    if (magic !== 0x46546c67) throw new RigFormatError(`expected a binary glTF (.glb) file, got ${data.byteLength} bytes without the 'glTF' header`);
    const gltf = await this.loader.parseAsync(data, "");
    const json = gltf.parser.json as { extensions?: Record<string, unknown> };
    const ext = json.extensions?.["SHIWA_rig"] as ShiwaRigExtension | undefined;
    if (ext === undefined) throw new RigFormatError("expected a .glb exported by shiwa (root extension SHIWA_rig), got a glTF without it");
    if (ext.version !== 1) throw new RigFormatError(`expected SHIWA_rig version 1, got ${String(ext.version)}`);
    const mesh = RigLoader.findFace(gltf.scene);
    if (mesh === null) throw new RigFormatError("expected a mesh (node 'face'), found none");
    const meshes = RigLoader.primitivesOf(gltf.scene, mesh);
    const targets = new Map<string, number>(Object.entries(mesh.morphTargetDictionary ?? {}));
    const geometry = mesh.geometry;
    const position = geometry.getAttribute("position") as BufferAttribute;
    const V = position.count;
    const morphs = (geometry.morphAttributes["position"] ?? []) as BufferAttribute[];
    const grid = ext.vertices?.grid;
    const scale = grid?.scale ?? 1;

    const muscles: MuscleData[] = ext.muscles.map((m) => RigLoader.sparseMuscle(m.name, morphs[m.target], scale));
    const parser = gltf.parser;
    const accessor = async (index: number | undefined, what: string): Promise<BufferAttribute> => {
      if (index === undefined) throw new RigFormatError(`expected the accessor '${what}' in SHIWA_rig, got none`);
      return (await parser.getDependency("accessor", index)) as BufferAttribute;
    };
    let perVertex = true;
    const wrinkles: WrinkleData[] = [];
    for (const w of ext.wrinkles) {
      const a = w.accessors;
      const base = { name: w.name, drivers: w.drivers, order: w.order, nS: w.n_s, orderT: w.order_t, nT: w.n_t };
      if (a === undefined || a.indices === undefined) {
        perVertex = false;
        wrinkles.push({ ...base, indices: new Uint32Array(0), v: new Float32Array(0), restOffset: new Float32Array(0), targetLo: new Float32Array(0),
          targetHi: new Float32Array(0), weight: new Float32Array(0), normal: new Float32Array(0), shift: new Float32Array(0) });
        continue;
      }
      const [indices, v, restOffset, targetLo, targetHi, weight, normal, shift] = await Promise.all([
        accessor(a.indices, `${w.name}.indices`), accessor(a.v, `${w.name}.v`), accessor(a.rest_offset, `${w.name}.rest_offset`),
        accessor(a.target_lo, `${w.name}.target_lo`), accessor(a.target_hi, `${w.name}.target_hi`), accessor(a.weight, `${w.name}.weight`),
        accessor(a.normal, `${w.name}.normal`), accessor(a.shift, `${w.name}.shift`),
      ]);
      const k = indices.count;
      for (const [label, attr, size] of [["v", v, 1], ["rest_offset", restOffset, 1], ["normal", normal, 3], ["shift", shift, 3]] as const) {
        if (attr.count !== k || attr.itemSize !== size) throw new RigFormatError(`expected ${k} x ${size} values for ${w.name}.${label}, got ${attr.count} x ${attr.itemSize}`);
      }
      const idx = Uint32Array.from(indices.array as ArrayLike<number>);
      for (let i = 0; i < k; i++) if ((idx[i] as number) >= V) throw new RigFormatError(`expected ${w.name}.indices below ${V}, got ${idx[i]}`);
      wrinkles.push({
        ...base, indices: idx, v: RigLoader.floats(v), restOffset: RigLoader.floats(restOffset), targetLo: RigLoader.floats(targetLo),
        targetHi: RigLoader.floats(targetHi), weight: RigLoader.floats(weight), normal: RigLoader.floats(normal), shift: RigLoader.floats(shift),
      });
    }
    const names = ext.joints.map((j) => j.name);
    const skinIndex = geometry.getAttribute("skinIndex") as BufferAttribute | undefined;
    const skinWeight = geometry.getAttribute("skinWeight") as BufferAttribute | undefined;
    const joints = skinIndex ? Uint32Array.from(skinIndex.array as ArrayLike<number>) : new Uint32Array(V * 4);
    const weights = skinWeight ? RigLoader.normalisedWeights(skinWeight) : RigLoader.rootWeights(V);
    const rig: RigData = {
      vertexCount: V,
      rest: RigLoader.positions(position, grid),
      muscles,
      wrinkles,
      skeleton: {
        names,
        parents: ext.joints.map((j) => (j.parent === null ? -1 : names.indexOf(j.parent))),
        pivots: Float64Array.from(ext.joints.flatMap((j) => j.pivot)),
        joints,
        weights,
      },
      drives: ext.drives,
    };
    const wrinkleMaps = await RigLoader.wrinkleMaps(ext, wrinkles, parser);
    return { gltf, scene: gltf.scene, mesh, meshes, extension: ext, rig, targets, perVertexWrinkles: perVertex && wrinkles.length > 0,
      wrinkleMaps, animations: gltf.animations };
  }

  /** The extension's wrinkle maps as textures (linear data, no mipmap-breaking colour space). */
  static async wrinkleMaps(ext: ShiwaRigExtension, wrinkles: WrinkleData[], parser: GLTF["parser"]): Promise<WrinkleMapSet | null> {
    const maps = ext.wrinkleMaps;
    if (maps === undefined || maps.regions.length === 0) return null;
    const texture = async (index: number): Promise<Texture> => (await parser.getDependency("texture", index)) as Texture;
    const [normals, masks] = await Promise.all([Promise.all(maps.normals.map(texture)), Promise.all(maps.masks.map(texture))]);
    const slots: WrinkleMapSet["slots"] = [];
    for (const r of maps.regions) {
      const region = wrinkles.findIndex((w) => w.name === r.region);
      const [mask, channel] = r.mask;
      if (region < 0) throw new RigFormatError(`expected the wrinkle map's region '${r.region}' among the rig's regions, got none`);
      if (r.normal < 0 || r.normal >= normals.length || mask < 0 || mask >= masks.length || channel < 0 || channel > 3) {
        throw new RigFormatError(`expected the wrinkle map of '${r.region}' to name one of ${normals.length} normal maps and a channel of ${masks.length} masks, got normal ${r.normal}, mask [${mask}, ${channel}]`);
      }
      slots.push({ region, normal: r.normal, mask, channel, nS: r.n_s ?? (wrinkles[region] as WrinkleData).nS });
    }
    return { normals, masks, slots };
  }

  /** The rig's mesh: the one with morph targets, else the one named "face", else the first. */
  static findFace(root: Object3D): SkinnedMesh | Mesh | null {
    const meshes: Mesh[] = [];
    root.traverse((o) => {
      if ((o as Mesh).isMesh) meshes.push(o as Mesh);
    });
    return meshes.find((m) => m.morphTargetDictionary !== undefined) ?? meshes.find((m) => m.name === "face") ?? meshes[0] ?? null;
  }

  /** The face's primitives: `face` and every other mesh drawing the same vertex list (three.js
   * makes one mesh per glTF primitive, sharing the attributes). */
  static primitivesOf(root: Object3D, face: SkinnedMesh | Mesh): Array<SkinnedMesh | Mesh> {
    const position = face.geometry.getAttribute("position");
    const out: Array<SkinnedMesh | Mesh> = [face];
    root.traverse((o) => {
      const m = o as Mesh;
      if (m.isMesh && m !== face && m.geometry.getAttribute("position") === position) out.push(m);
    });
    return out;
  }

  /** A dense morph target as (indices, displacement) over its nonzero rows; `scale` takes a
   * delta on the position grid (normalised shorts) to metres (1 for float32 metres). */
  static sparseMuscle(name: string, attr: BufferAttribute | undefined, scale = 1): MuscleData {
    if (attr === undefined) throw new RigFormatError(`expected a morph target for the muscle '${name}', got none`);
    const a = attr.array as ArrayLike<number>;
    const rows: number[] = [];
    for (let i = 0; i < attr.count; i++) if (a[3 * i] !== 0 || a[3 * i + 1] !== 0 || a[3 * i + 2] !== 0) rows.push(i);
    const displacement = new Float32Array(rows.length * 3);
    rows.forEach((r, k) => {
      // getX() de-normalises integer deltas (KHR_mesh_quantization)
      displacement[3 * k] = scale * attr.getX(r);
      displacement[3 * k + 1] = scale * attr.getY(r);
      displacement[3 * k + 2] = scale * attr.getZ(r);
    });
    return { name, indices: Uint32Array.from(rows), displacement };
  }

  /** The rest positions in metres: float32 as they are, or normalised shorts off the grid. */
  private static positions(attr: BufferAttribute, grid: { offset: [number, number, number]; scale: number } | undefined): Float32Array {
    if (grid === undefined) return Float32Array.from(attr.array as ArrayLike<number>);
    const out = new Float32Array(attr.count * 3);
    for (let i = 0; i < attr.count; i++) {
      out[3 * i] = grid.offset[0] + grid.scale * attr.getX(i);
      out[3 * i + 1] = grid.offset[1] + grid.scale * attr.getY(i);
      out[3 * i + 2] = grid.offset[2] + grid.scale * attr.getZ(i);
    }
    return out;
  }

  private static floats(attr: BufferAttribute): Floats {
    return Float32Array.from(attr.array as ArrayLike<number>);
  }

  private static normalisedWeights(attr: BufferAttribute): Float32Array {
    // WEIGHTS_0 may be normalised integers; getX() de-normalises.
    const out = new Float32Array(attr.count * 4);
    for (let i = 0; i < attr.count; i++) {
      out[4 * i] = attr.getX(i);
      out[4 * i + 1] = attr.getY(i);
      out[4 * i + 2] = attr.getZ(i);
      out[4 * i + 3] = attr.getW(i);
    }
    return out;
  }

  private static rootWeights(V: number): Float32Array {
    const w = new Float32Array(V * 4);
    for (let i = 0; i < V; i++) w[4 * i] = 1;
    return w;
  }
}

