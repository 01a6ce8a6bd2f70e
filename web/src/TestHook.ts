import type { Viewer } from "./Viewer";
import type { ControlPanel } from "./ControlPanel";
import type { WrinkleMode } from "./WrinkleMaterial";

/** What `window.shiwa` offers to scripts and the browser tests. */
export interface ShiwaHookApi {
  ready: boolean;
  error: string | null;
  setControls(values: Record<string, number>): void;
  preset(name: string, value?: number): void;
  setShape(values: { nS?: number | Record<string, number>; nT?: number | Record<string, number> }): void;
  setMode(mode: WrinkleMode): void;
  /** flat shading (normals from the drawn triangles: only the geometry shows) on/off */
  setFlatShading(on: boolean): void;
  project(name: string): { x: number; y: number } | null;
  info(): Record<string, unknown>;
  stats(): { updateMs: number; frameMs: number; fps: number; frames: number; lastUpdateMs: number };
  /** resolves after `n` more frames were drawn (default 2) */
  settle(n?: number): Promise<void>;
  setContinuous(on: boolean): void;
  loadGlb(data: ArrayBuffer | string): Promise<void>;
  playDemo(): Promise<void>;
  /** the live loop's per-frame update times, ms (the last few thousand frames) */
  updateLog(): number[];
  /** mean ms of `n` back-to-back rig updates (one timing around all: finer than the clock) */
  benchUpdate(n: number): number;
  /** mean ms of `n` CPU evaluations of the whole mesh (RigEvaluator: the reference the GPU path replaces) */
  benchCpuEvaluate(n: number): number;
}

/** A small scripting surface on `window.shiwa` (used by the browser tests and bench). */
export class TestHook {
  static install(viewer: Viewer, panel: ControlPanel, load: (data: ArrayBuffer | string) => Promise<void>, playDemo: () => Promise<void>): ShiwaHookApi {
    const waiting: Array<{ left: number; resolve: () => void }> = [];
    const previous = viewer.onFrame;
    viewer.onFrame = (v) => {
      previous?.(v);
      for (let i = waiting.length - 1; i >= 0; i--) {
        const w = waiting[i];
        if (w === undefined) continue;
        w.left--;
        if (w.left <= 0) {
          waiting.splice(i, 1);
          w.resolve();
        }
      }
      if (waiting.length > 0) v.invalidate();
    };
    const regionValues = (x: number | Record<string, number> | undefined, out: Float64Array) => {
      if (x === undefined || viewer.asset === null) return;
      viewer.asset.rig.wrinkles.forEach((w, r) => {
        const v = typeof x === "number" ? x : x[w.name];
        if (v !== undefined) out[r] = v;
      });
    };
    const api: ShiwaHookApi = {
      ready: false,
      error: null,
      setControls: (values) => panel.setControls(values),
      preset: (name, value = 1) => panel.setControls({ [name]: value }),
      setShape: (values) => {
        regionValues(values.nS, viewer.frame.nS);
        regionValues(values.nT, viewer.frame.nT);
        viewer.invalidate();
      },
      setMode: (mode) => viewer.setMode(mode),
      setFlatShading: (on) => {
        const m = viewer.asset?.mesh.material;
        for (const x of m === undefined ? [] : Array.isArray(m) ? m : [m]) {
          (x as { flatShading?: boolean }).flatShading = on;
          x.needsUpdate = true;
        }
        viewer.invalidate();
      },
      project: (name) => viewer.project(name),
      info: () => {
        const a = viewer.asset;
        const d = viewer.driver;
        return {
          vertexCount: a?.rig.vertexCount ?? 0,
          triangles: a === null ? 0 : (a.mesh.geometry.index?.count ?? 0) / 3,
          targets: a === null ? [] : [...a.targets.keys()],
          muscles: a?.rig.muscles.map((m) => m.name) ?? [],
          regions: a?.rig.wrinkles.map((w) => w.name) ?? [],
          presets: a?.extension.presets ?? [],
          joints: a?.rig.skeleton.names ?? [],
          mode: viewer.frame.mode,
          shader: d?.wrinkles !== null && d !== null,
          overfull: d?.wrinkles?.overfull ?? 0,
          wrinkleMaps: d?.wrinkles?.maps?.normals.length ?? 0,
          mapsOn: d?.wrinkles?.mapsOn ?? false,
          influences: a === null ? [] : [...(a.mesh.morphTargetInfluences ?? [])],
          timeWeights: d === null ? [] : [...d.regionWeight],
          playing: viewer.playing,
          performance: viewer.performance?.label ?? null,
        };
      },
      stats: () => ({ ...viewer.stats }),
      settle: (n = 2) =>
        new Promise<void>((resolve) => {
          waiting.push({ left: n, resolve });
          viewer.invalidate();
        }),
      setContinuous: (on) => {
        viewer.options.continuous = on;
        viewer.invalidate();
      },
      loadGlb: (data) => load(data),
      playDemo: () => playDemo(),
      updateLog: () => {
        const k = Math.min(viewer.updateLogCount, viewer.updateLog.length);
        return Array.from(viewer.updateLog.subarray(0, k));
      },
      benchUpdate: (n) => {
        const d = viewer.driver;
        if (d === null) return NaN;
        const t0 = performance.now();
        for (let i = 0; i < n; i++) d.update(viewer.frame);
        return (performance.now() - t0) / n;
      },
      benchCpuEvaluate: (n) => {
        const d = viewer.driver;
        const e = viewer.evaluator;
        if (d === null || e === null) return NaN;
        const out = new Float32Array(e.rig.vertexCount * 3);
        d.controlMap.resolveValues(viewer.frame.controls);
        const acts = d.controlMap.toRecord();
        const t0 = performance.now();
        for (let i = 0; i < n; i++) e.evaluate(acts, out, { nS: null, nT: null, head: viewer.frame.head });
        return (performance.now() - t0) / n;
      },
    };
    (window as unknown as { shiwa: ShiwaHookApi }).shiwa = api;
    return api;
  }
}
