/**
 * The viewer's GPU path, emulated on the CPU from exactly the data it hands the GPU: the .glb
 * exported by shiwa (parsed by three's GLTFLoader), the morph influences and wrinkle uniforms
 * set by RigDriver, the packed per-vertex slots of WrinkleMaterial (the vertex shader's formula)
 * and three's own skinning (SkinnedMesh.applyBoneTransform, the same bone matrices the shader
 * uses). Compared with Python's RigRuntime.evaluate (float32 data: 1e-5 of the mesh's size).
 */
import { BufferAttribute, type SkinnedMesh, Vector3 } from "three";
import { describe, expect, it } from "vitest";
import { Blend } from "../../src/Blend";
import type { RegionValues } from "../../src/RigData";
import { RigDriver } from "../../src/RigDriver";
import { RigEvaluator } from "../../src/RigEvaluator";
import { RigLoader, RigFormatError } from "../../src/RigLoader";
import { loadVectors } from "./vectors";

const vectors = loadVectors();
const glb = vectors.glb;

function bytes(b64: string): ArrayBuffer {
  const buf = Buffer.from(b64, "base64");
  return buf.buffer.slice(buf.byteOffset, buf.byteOffset + buf.byteLength) as ArrayBuffer;
}

function regionArray(values: RegionValues, names: string[], defaults: Float64Array): Float64Array {
  const out = Float64Array.from(defaults);
  names.forEach((n, r) => (out[r] = RigEvaluator.pick(values, n, defaults[r] as number)));
  return out;
}

describe.skipIf(glb === undefined)("GPU path (emulated) against RigRuntime.evaluate", () => {
  it("loads the exported rig with its SHIWA_rig data", async () => {
    const asset = await new RigLoader().parse(bytes(glb ?? ""));
    expect(asset.rig.vertexCount).toBe(vectors.rig.vertexCount);
    expect(asset.rig.muscles.map((m) => m.name)).toEqual(vectors.rig.muscles.map((m) => m.name));
    expect(asset.rig.wrinkles.map((w) => w.name)).toEqual(vectors.rig.wrinkles.map((w) => w.name));
    expect(asset.perVertexWrinkles).toBe(true);
    expect((asset.mesh as SkinnedMesh).isSkinnedMesh).toBe(true);
  });

  it("every frame: morphs + shader wrinkles + three's skinning", async () => {
    const asset = await new RigLoader().parse(bytes(glb ?? ""));
    const driver = new RigDriver(asset);
    const gpu = driver.wrinkles;
    if (gpu === null) throw new Error("expected the shader path");
    const mesh = asset.mesh as SkinnedMesh;
    const g = mesh.geometry;
    const pos = g.getAttribute("position") as BufferAttribute;
    const morphs = (g.morphAttributes["position"] ?? []) as BufferAttribute[];
    const slots = [0, 1].map((k) => ({
      s: g.getAttribute(`shiwaSlot${k}`) as BufferAttribute,
      n: g.getAttribute(`shiwaNormal${k}`) as BufferAttribute,
      sh: g.getAttribute(`shiwaShift${k}`) as BufferAttribute,
    }));
    const names = asset.rig.wrinkles.map((w) => w.name);
    const defaults = driver.defaultShape();
    const v = new Vector3();
    const V = pos.count;
    let scale = 0;
    for (let i = 0; i < vectors.rig.rest.length; i++) scale = Math.max(scale, Math.abs(vectors.rig.rest[i] as number));
    for (const [fi, f] of vectors.frames.entries()) {
      driver.update({
        controls: driver.controlMap.valuesOf(f.activations),
        nS: regionArray(f.n_s, names, defaults.nS),
        nT: regionArray(f.n_t, names, defaults.nT),
        mode: "shader",
        head: f.head ?? null,
      });
      const influences = mesh.morphTargetInfluences ?? [];
      asset.scene.updateMatrixWorld(true); // as the renderer does before drawing
      mesh.skeleton.update();
      let worstMorph = 0;
      let worst = 0;
      for (let i = 0; i < V; i++) {
        v.fromBufferAttribute(pos, i);
        morphs.forEach((m, t) => {
          const w = influences[t] ?? 0;
          if (w !== 0) v.addScaledVector(new Vector3().fromBufferAttribute(m, i), w);
        });
        for (const { s, n, sh } of slots) {
          const r = s.getX(i);
          if (r < 0) continue;
          const tw = gpu.timeWeight[r] as number;
          const R = Blend.value(s.getY(i), gpu.nS[r] as number, gpu.order[r] as number);
          const radial = s.getZ(i) + R * s.getW(i);
          v.x += tw * (sh.getX(i) + n.getX(i) * radial);
          v.y += tw * (sh.getY(i) + n.getY(i) * radial);
          v.z += tw * (sh.getZ(i) + n.getZ(i) * radial);
        }
        for (let c = 0; c < 3; c++) worstMorph = Math.max(worstMorph, Math.abs(v.getComponent(c) - (f.morphed[3 * i + c] as number)));
        mesh.applyBoneTransform(i, v);
        for (let c = 0; c < 3; c++) worst = Math.max(worst, Math.abs(v.getComponent(c) - (f.vertices[3 * i + c] as number)));
      }
      expect(worstMorph / scale, `frame ${fi} morphed`).toBeLessThan(1e-5);
      expect(worst / scale, `frame ${fi} skinned`).toBeLessThan(1e-5);
      // the baked wrinkle morph targets stay at 0 on the shader path
      asset.rig.wrinkles.forEach((w) => expect(influences[asset.targets.get(`wrinkle_${w.name}`) ?? -1], w.name).toBe(0));
    }
  });

  it("morph mode uses the baked wrinkle targets instead (weights R(t; n_t)), off uses none", async () => {
    const asset = await new RigLoader().parse(bytes(glb ?? ""));
    const driver = new RigDriver(asset);
    const d = driver.defaultShape();
    const frame = { controls: driver.controlMap.valuesOf({ frontalis_inner_left: 0.7 }), nS: d.nS, nT: d.nT, mode: "morph" as const, head: null };
    driver.update(frame);
    const inf = asset.mesh.morphTargetInfluences ?? [];
    const forehead = asset.rig.wrinkles[0];
    if (forehead === undefined) throw new Error("no region");
    expect(inf[asset.targets.get("wrinkle_forehead") ?? -1]).toBeCloseTo(RigEvaluator.timeWeight(forehead, 0.7), 12);
    expect(driver.wrinkles?.timeWeight[0]).toBe(0);
    driver.update({ ...frame, mode: "off" });
    expect(inf[asset.targets.get("wrinkle_forehead") ?? -1]).toBe(0);
    expect(inf[asset.targets.get("frontalis_inner_left") ?? -1]).toBeCloseTo(0.7, 6);
  });

  it.skipIf(vectors.glbLean === undefined)("a lean file (positions on the grid of shorts) loads to the same metres, and three skins it there", async () => {
    const full = await new RigLoader().parse(bytes(glb ?? ""));
    const lean = await new RigLoader().parse(bytes(vectors.glbLean ?? ""));
    expect(lean.extension.vertices?.grid?.scale).toBeGreaterThan(0);
    expect(lean.perVertexWrinkles).toBe(false);
    const V = full.rig.vertexCount;
    expect(lean.rig.vertexCount).toBe(V);
    const grid = 5e-6 + 1e-7; // the grid's rounding (docs/export.md), plus float32's
    let worst = 0;
    for (let i = 0; i < 3 * V; i++) worst = Math.max(worst, Math.abs((lean.rig.rest[i] as number) - (full.rig.rest[i] as number)));
    expect(worst).toBeLessThan(grid);
    full.rig.muscles.forEach((m, k) => {
      const dense = new Float64Array(3 * V);
      const l = lean.rig.muscles[k];
      if (l === undefined) throw new Error(`no muscle ${m.name} in the lean file`);
      l.indices.forEach((v, r) => [0, 1, 2].forEach((c) => (dense[3 * v + c] = l.displacement[3 * r + c] as number)));
      m.indices.forEach((v, r) => [0, 1, 2].forEach((c) => expect(Math.abs((dense[3 * v + c] as number) - (m.displacement[3 * r + c] as number))).toBeLessThan(grid)));
    });
    const mesh = lean.mesh as SkinnedMesh; // three's skinning undoes the grid through the inverse bind matrices
    lean.scene.updateMatrixWorld(true);
    const p = new Vector3();
    for (let i = 0; i < V; i += Math.max(1, Math.floor(V / 50))) {
      mesh.getVertexPosition(i, p);
      expect(Math.abs(p.x - (full.rig.rest[3 * i] as number)) + Math.abs(p.y - (full.rig.rest[3 * i + 1] as number)) + Math.abs(p.z - (full.rig.rest[3 * i + 2] as number))).toBeLessThan(3 * grid);
    }
  });

  it("loads a rig without morph targets (head joint only) and drives it", async () => {
    const asset = await new RigLoader().parse(bytes(vectors.glbBare ?? ""));
    expect(asset.rig.muscles).toEqual([]);
    expect(asset.rig.wrinkles).toEqual([]);
    expect(asset.perVertexWrinkles).toBe(false);
    const driver = new RigDriver(asset);
    expect(driver.wrinkles).toBeNull();
    const d = driver.defaultShape();
    driver.update({ controls: driver.controlMap.valuesOf({ happiness: 1 }), nS: d.nS, nT: d.nT, mode: "morph", head: [0.3, 0, 0] });
    const head = (asset.mesh as SkinnedMesh).skeleton.bones[0];
    expect(head?.name).toBe("head");
    expect(head?.quaternion.y).toBeCloseTo(Math.sin(0.15), 12);
  });

  it("a frame's update allocates nothing: no garbage collection over 3 million updates", async () => {
    const { PerformanceObserver } = await import("node:perf_hooks");
    const asset = await new RigLoader().parse(bytes(glb ?? ""));
    const driver = new RigDriver(asset);
    const d = driver.defaultShape();
    const frame = {
      controls: driver.controlMap.valuesOf({ frontalis_inner_left: 0.6, jaw: 0.4, zygomaticus_major_right: 0.3, eyelid_left: 0.5 }),
      nS: d.nS, nT: d.nT, mode: "shader" as const, head: [0.1, -0.2, 0.05] as const,
    };
    for (let i = 0; i < 50_000; i++) driver.update(frame); // warm up: compile, optimise
    let collections = 0;
    const observer = new PerformanceObserver((list) => (collections += list.getEntries().length));
    observer.observe({ entryTypes: ["gc"] });
    await new Promise((r) => setTimeout(r, 20));
    collections = 0;
    for (let i = 0; i < 3_000_000; i++) driver.update(frame);
    await new Promise((r) => setTimeout(r, 100)); // the observer reports asynchronously
    observer.disconnect();
    // 16 bytes per update would be 48 MB of garbage: several collections
    expect(collections).toBeLessThanOrEqual(1);
  });

  it("rejects files that are not shiwa rigs, saying what came", async () => {
    const loader = new RigLoader();
    await expect(loader.parse(new TextEncoder().encode("not a glb at all").buffer as ArrayBuffer)).rejects.toThrow(/expected a binary glTF/);
    // a valid glb without SHIWA_rig: strip the extension from the JSON chunk
    const buf = Buffer.from(glb ?? "", "base64");
    const jsonLen = buf.readUInt32LE(12);
    const doc = JSON.parse(buf.subarray(20, 20 + jsonLen).toString("utf-8")) as Record<string, unknown>;
    delete doc["extensions"];
    delete doc["extensionsUsed"];
    let text = Buffer.from(JSON.stringify(doc));
    text = Buffer.concat([text, Buffer.alloc((4 - (text.length % 4)) % 4, 0x20)]);
    const bin = buf.subarray(20 + jsonLen);
    const header = Buffer.alloc(20);
    header.writeUInt32LE(0x46546c67, 0);
    header.writeUInt32LE(2, 4);
    header.writeUInt32LE(20 + text.length + bin.length, 8);
    header.writeUInt32LE(text.length, 12);
    header.writeUInt32LE(0x4e4f534a, 16);
    const plain = Buffer.concat([header, text, bin]);
    await expect(loader.parse(plain.buffer.slice(plain.byteOffset, plain.byteOffset + plain.length) as ArrayBuffer)).rejects.toThrow(RigFormatError);
    await expect(loader.parse(plain.buffer.slice(plain.byteOffset, plain.byteOffset + plain.length) as ArrayBuffer)).rejects.toThrow(/SHIWA_rig/);
  });
});
