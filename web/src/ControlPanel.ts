import GUI from "lil-gui";
import type { Controller } from "lil-gui";
import type { Viewer } from "./Viewer";

/** Face regions for grouping sliders, by actuator (the subject's left and right together). */
const REGION_OF_ACTUATOR: ReadonlyArray<[RegExp, string]> = [
  [/^(frontalis|corrugator|procerus)/, "Forehead and brows"],
  [/^(orbicularis_oculi|eyelid|eye_look)/, "Eyes"],
  [/^(levator_labii|zygomaticus|risorius)/, "Cheeks and nose"],
  [/^(depressor_anguli|orbicularis_oris|mentalis|jaw)/, "Mouth and jaw"],
];
const REGIONS = [...REGION_OF_ACTUATOR.map(([, r]) => r), "Other"];
const AU = /^AU\d+[LR]?$/;

export interface ControlPanelActions {
  playDemo: () => void;
  openFile: () => void;
  /** switch to "send my face" (the webcam tracked in the page) */
  sendFace: () => void;
}

/**
 * The panel: emotion presets, action-unit and muscle sliders grouped by face region, n_s and
 * n_t per wrinkle region, wrinkles on/off, the timeline player. It edits the viewer's
 * `controls` values and `frame` arrays in place.
 */
export class ControlPanel {
  private gui: GUI | null = null;
  private readonly viewer: Viewer;
  private readonly actions: ControlPanelActions;
  private sliders: Controller[] = [];
  private timeSlider: Controller | null = null;
  readonly player = { playing: false, loop: true, time: 0, source: "none" };
  private readonly toggles = { wrinkles: true, gpu: true };

  constructor(viewer: Viewer, actions: ControlPanelActions) {
    this.viewer = viewer;
    this.actions = actions;
  }

  static regionOf(actuator: string): string {
    for (const [re, region] of REGION_OF_ACTUATOR) if (re.test(actuator)) return region;
    return "Other";
  }

  /** Rebuild for the viewer's current rig. */
  build(): void {
    this.gui?.destroy();
    this.sliders = [];
    const viewer = this.viewer;
    const driver = viewer.driver;
    const asset = viewer.asset;
    if (driver === null || asset === null) return;
    const gui = new GUI({ title: "shiwa" });
    gui.domElement.id = "panel";
    this.gui = gui;
    const map = driver.controlMap;
    // lil-gui edits object properties: one accessor per control onto the values array
    const controls: Record<string, number> = {};
    const bind = (name: string) => {
      const i = map.indexOf(name);
      Object.defineProperty(controls, name, {
        get: () => viewer.controls[i] ?? 0,
        set: (v: number) => {
          viewer.controls[i] = v;
        },
        enumerable: true,
        configurable: true,
      });
    };
    const onTouch = () => {
      if (viewer.performance !== null) viewer.stop();
      viewer.invalidate();
    };

    const expr = gui.addFolder("Expression");
    for (const p of asset.extension.presets) {
      if (map.indexOf(p) < 0) continue;
      bind(p);
      this.sliders.push(expr.add(controls, p, 0, 1, 0.01).onChange(onTouch));
    }
    expr.add({ neutral: () => this.setControls({}) }, "neutral");

    const byRegion = new Map<string, { aus: string[]; muscles: string[] }>(REGIONS.map((r) => [r, { aus: [], muscles: [] }]));
    for (const name of map.names) {
      const isAu = AU.test(name);
      const isActuator = map.actuators.includes(name);
      if (!isAu && !isActuator) continue;
      const row = map.row(name);
      if (row.length === 0) continue;
      let best = row[0] as [string, number];
      for (const r of row) if (Math.abs(r[1]) > Math.abs(best[1])) best = r;
      const entry = byRegion.get(ControlPanel.regionOf(best[0]));
      if (entry === undefined) continue;
      (isAu ? entry.aus : entry.muscles).push(name);
    }
    for (const [region, { aus, muscles }] of byRegion) {
      if (aus.length + muscles.length === 0) continue;
      const f = gui.addFolder(region).close();
      for (const n of aus) {
        bind(n);
        this.sliders.push(f.add(controls, n, 0, 1, 0.01).onChange(onTouch));
      }
      for (const n of muscles) {
        bind(n);
        this.sliders.push(f.add(controls, n, 0, 1, 0.01).name(n.replace(/_/g, " ")).onChange(onTouch));
      }
    }

    const wr = gui.addFolder("Wrinkles");
    this.toggles.wrinkles = viewer.frame.mode !== "off";
    this.toggles.gpu = driver.wrinkles !== null;
    const applyMode = () => viewer.setMode(!this.toggles.wrinkles ? "off" : this.toggles.gpu ? "shader" : "morph");
    wr.add(this.toggles, "wrinkles").name("wrinkles on").onChange(applyMode);
    const gpu = wr.add(this.toggles, "gpu").name("live n_s (shader)").onChange(applyMode);
    if (driver.wrinkles === null) gpu.disable();
    asset.rig.wrinkles.forEach((w, r) => {
      const f = wr.addFolder(w.name).close();
      const shape = {
        get n_s(): number { return viewer.frame.nS[r] as number; },
        set n_s(x: number) { viewer.frame.nS[r] = x; },
        get n_t(): number { return viewer.frame.nT[r] as number; },
        set n_t(x: number) { viewer.frame.nT[r] = x; },
      };
      f.add(shape, "n_s", -0.95, 8, 0.01).name("n_s (shape)").onChange(() => viewer.invalidate());
      f.add(shape, "n_t", -0.95, 8, 0.01).name("n_t (time)").onChange(() => viewer.invalidate());
    });

    const tl = gui.addFolder("Timeline");
    tl.add({ demo: () => this.actions.playDemo() }, "demo").name("play the demo sequence");
    tl.add({ open: () => this.actions.openFile() }, "open").name("open CSV / timeline / .glb…");
    tl.add({ download: () => window.open("rig.glb", "_blank") }, "download").name("download the served rig (.glb)");
    tl.add(this.player, "source").name("playing").disable().listen();
    this.timeSlider = tl.add(this.player, "time", 0, 1, 0.001).name("time (s)").disable().listen();
    tl.add({ pause: () => this.togglePause() }, "pause").name("pause / resume");
    tl.add({ stop: () => viewer.stop() }, "stop");
    tl.add(this.player, "loop").onChange((v: boolean) => (viewer.loop = v));
    tl.add(viewer.options, "continuous").name("draw every frame").onChange(() => viewer.invalidate());

    const live = gui.addFolder("Live");
    live.add({ send: () => this.actions.sendFace() }, "send").name("send my face (webcam)…");
  }

  /** Every slider's value from `values` (others 0); stops a playing performance. */
  setControls(values: Readonly<Record<string, number>>): void {
    const viewer = this.viewer;
    if (viewer.performance !== null) viewer.stop();
    viewer.controls.fill(0);
    for (const [k, v] of Object.entries(values)) viewer.setControl(k, v);
    for (const s of this.sliders) s.updateDisplay();
    viewer.invalidate();
  }

  togglePause(): void {
    const v = this.viewer;
    if (v.performance === null) return;
    v.playing = !v.playing;
    v.invalidate();
  }

  /** Keep the player's readout in step (called once per drawn frame; no allocation). */
  refresh(): void {
    const v = this.viewer;
    this.player.playing = v.playing;
    this.player.time = Math.round(v.playTime * 1000) / 1000;
    const label = v.performance?.label ?? "none";
    if (this.player.source !== label) {
      this.player.source = label;
      this.timeSlider?.max(Math.max(v.performance?.duration ?? 1, 1e-3));
    }
  }
}
