import { describe, expect, it } from "vitest";
import { Blend } from "../../src/Blend";
import { ControlMap } from "../../src/ControlMap";
import { RigEvaluator } from "../../src/RigEvaluator";
import { loadVectors, maxRelativeError, rigFromVectors } from "./vectors";

const vectors = loadVectors();
const TOL = vectors.tolerance.relative;
const rig = rigFromVectors(vectors);

describe("Blend (eq. 7-9) against shiwa.blend", () => {
  it("covers orders 1-4 and n from -1 to 10", () => {
    expect(new Set(vectors.blend.map((c) => c.order))).toEqual(new Set([1, 2, 3, 4]));
    expect(vectors.blend.some((c) => c.n === -1)).toBe(true);
  });
  for (const c of vectors.blend) {
    it(`order ${c.order}, n ${c.n}`, () => {
      const r = c.v.map((v) => Blend.value(v, c.n, c.order));
      expect(maxRelativeError(r, c.r)).toBeLessThanOrEqual(TOL);
      expect(r[0]).toBe(0);
      expect(r[r.length - 1]).toBe(1);
    });
  }
  it("rejects n < -1 and non-integer orders", () => {
    expect(() => Blend.check(-1.5, 2)).toThrow(/n >= -1/);
    expect(() => Blend.check(0, 1.5)).toThrow(/integer order/);
    expect(() => Blend.check(Number.NaN, 2)).toThrow(/finite/);
  });
});

describe("WrinkleField math against shiwa.runtime.fields", () => {
  it("D(n_s) for each region and n_s (eq. 4-5)", () => {
    expect(vectors.wrinkleDisplacement.length).toBeGreaterThan(5);
    for (const c of vectors.wrinkleDisplacement) {
      const w = rig.wrinkles.find((x) => x.name === c.region);
      expect(w, c.region).toBeDefined();
      if (w === undefined) continue;
      const out = new Float64Array(w.indices.length * 3);
      RigEvaluator.wrinkleDisplacement(w, c.n_s, out);
      expect(maxRelativeError(out, c.displacement), `${c.region} n_s=${c.n_s}`).toBeLessThanOrEqual(TOL);
    }
  });
  it("time weights R(t; n_t) (eq. 6)", () => {
    for (const c of vectors.timeWeight) {
      const w = rig.wrinkles.find((x) => x.name === c.region);
      if (w === undefined) throw new Error(`no region ${c.region}`);
      const r = c.t.map((t) => RigEvaluator.timeWeight(w, t, c.n_t));
      expect(maxRelativeError(r, c.r), `${c.region} n_t=${c.n_t}`).toBeLessThanOrEqual(TOL);
    }
  });
  it("region activations t = clip(sum w a)", () => {
    for (const c of vectors.regionActivation) {
      for (const w of rig.wrinkles) {
        expect(RigEvaluator.regionActivation(w, c.activations)).toBeCloseTo(c.t[w.name] ?? NaN, 12);
      }
    }
  });
});

describe("RigEvaluator frames (morph + skin) against RigRuntime.evaluate", () => {
  const evaluator = new RigEvaluator(rig);
  const out = new Float64Array(rig.vertexCount * 3);
  vectors.frames.forEach((f, i) => {
    it(`frame ${i}: ${JSON.stringify(f.activations)}`, () => {
      evaluator.morphed(f.activations, out, f.n_s, f.n_t);
      expect(maxRelativeError(out, f.morphed)).toBeLessThanOrEqual(TOL);
      evaluator.evaluate(f.activations, out, { nS: f.n_s, nT: f.n_t, head: f.head ?? null });
      expect(maxRelativeError(out, f.vertices)).toBeLessThanOrEqual(TOL);
    });
  });
  it("the frames move the mesh (the comparison is not trivially at rest)", () => {
    const moved = vectors.frames.filter((f) => maxRelativeError(f.vertices, vectors.rig.rest) > 1e-3);
    expect(moved.length).toBeGreaterThanOrEqual(vectors.frames.length - 1);
  });
});

describe("ControlMap against shiwa.runtime.controls.resolve", () => {
  const c = vectors.controls;
  it.skipIf(c === undefined)("sums the linear maps and clips to [0, 1]", () => {
    if (c === undefined) return;
    const actuators = [...new Set(Object.values(c.map).flatMap((row) => Object.keys(row)))];
    const map = new ControlMap(actuators, c.map);
    for (const e of c.examples) {
      map.resolve(e.controls);
      const record = map.toRecord();
      for (const a of actuators) expect(record[a], `${a} from ${JSON.stringify(e.controls)}`).toBeCloseTo(e.actuators[a] ?? 0, 12);
    }
  });
  it("clips sums to [0, 1] and ignores unknown names", () => {
    const map = new ControlMap(["a", "b"], { up: { a: 0.7, b: -0.5 }, both: { a: 0.6, b: 0.2 } });
    map.resolve({ up: 1, both: 1, nonsense: 1 });
    expect(map.toRecord()).toEqual({ a: 1, b: 0 });
    map.resolve({ both: 0.5, b: 0.4 });
    expect(map.toRecord()["a"]).toBeCloseTo(0.3, 15);
    expect(map.toRecord()["b"]).toBeCloseTo(0.5, 15);
    // the per-frame path: values aligned with map.names
    const values = new Float64Array(map.names.length);
    values[map.indexOf("both")] = 0.25;
    expect(map.resolveValues(values)[0]).toBeCloseTo(0.15, 15);
    values[map.indexOf("a")] = 0.5;
    expect(map.resolveValues(values)[0]).toBeCloseTo(0.65, 15);
    expect(map.indexOf("nonsense")).toBe(-1);
    expect(map.names).toEqual(["up", "both", "a", "b"]);
  });
});
