import {
  AmbientLight, Box3, Color, DirectionalLight, HemisphereLight, MeshPhysicalMaterial, type MeshStandardMaterial, type Mesh,
  PerspectiveCamera, Scene, SRGBColorSpace, ACESFilmicToneMapping, Vector3, WebGLRenderer,
} from "three";
import { OrbitControls } from "three/addons/controls/OrbitControls.js";
import type { Performance, PerformanceFrame } from "./Performance";
import { RigDriver, type FrameInput } from "./RigDriver";
import { RigLoader, type RigAsset } from "./RigLoader";
import { RigEvaluator } from "./RigEvaluator";
import type { WrinkleMode } from "./WrinkleMaterial";

export interface ViewerOptions {
  /** render every animation frame (true) or only when something changed (false) */
  continuous?: boolean;
  background?: number;
  /** device pixel ratio cap (software WebGL is slow at high ratios) */
  maxPixelRatio?: number;
}

export const VIEWER_DEFAULTS: Required<ViewerOptions> = { continuous: false, background: 0x1d2024, maxPixelRatio: 2 };

const UPDATE_LOG = 4096;
const _v = new Vector3();
const _box = new Box3();
const _size = new Vector3();

/**
 * The scene: renderer, orbit camera, lights that rake across the skin (so 1 mm furrows cast
 * visible shading), a skin-like physical material, and the loaded rig driven every frame.
 */
export class Viewer {
  readonly renderer: WebGLRenderer;
  readonly scene = new Scene();
  readonly camera = new PerspectiveCamera(28, 1, 0.01, 20);
  readonly orbit: OrbitControls;
  readonly loader = new RigLoader();
  readonly options: Required<ViewerOptions>;
  asset: RigAsset | null = null;
  driver: RigDriver | null = null;
  evaluator: RigEvaluator | null = null;
  /** the state the panel edits and the update reads; never replaced, only written */
  readonly frame: FrameInput;
  /** the panel's control values, aligned with the rig's `ControlMap.names` */
  controls: Float64Array = new Float64Array(0);
  performance: Performance | null = null;
  private performanceFrame: PerformanceFrame | null = null;
  /** a performance's values mapped onto the rig's controls, and where each one goes */
  private performanceValues: Float64Array = new Float64Array(0);
  private performanceIndex: Int32Array = new Int32Array(0);
  playing = false;
  loop = true;
  playTime = 0;
  private lastTick = -1;
  private dirty = true;
  private frames = 0;
  private updateSum = 0;
  private statsStart = -1;
  private statsFrames = 0;
  /** the last UPDATE_LOG per-frame update times, ms (a ring; `updateLogCount` written so far) */
  readonly updateLog = new Float64Array(UPDATE_LOG);
  updateLogCount = 0;
  /** averages over the last half second, for the readout */
  readonly stats = { updateMs: 0, frameMs: 0, fps: 0, frames: 0, lastUpdateMs: 0 };
  onFrame: ((viewer: Viewer) => void) | null = null;
  private readonly container: HTMLElement;

  constructor(container: HTMLElement, options: ViewerOptions = {}) {
    this.options = { ...VIEWER_DEFAULTS, ...options };
    this.container = container;
    this.renderer = new WebGLRenderer({ antialias: true, powerPreference: "high-performance" });
    this.renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, this.options.maxPixelRatio));
    this.renderer.outputColorSpace = SRGBColorSpace;
    this.renderer.toneMapping = ACESFilmicToneMapping;
    this.renderer.toneMappingExposure = 1.0;
    container.appendChild(this.renderer.domElement);
    this.scene.background = new Color(this.options.background);
    this.orbit = new OrbitControls(this.camera, this.renderer.domElement);
    this.orbit.enableDamping = false;
    this.orbit.zoomToCursor = true;
    this.orbit.addEventListener("change", () => this.invalidate());
    this.frame = { controls: this.controls, nS: new Float64Array(0), nT: new Float64Array(0), mode: "shader", head: null };
    this.addLights();
    window.addEventListener("resize", () => this.resize());
    this.resize();
    this.renderer.setAnimationLoop((t) => this.tick(t));
  }

  private addLights(): void {
    // A warm key from above and to the subject's right at a raking angle brings out furrows;
    // a cool, weak fill and a rim keep the shadowed side readable.
    this.scene.add(new HemisphereLight(0xdde6ff, 0x3a2a22, 0.55));
    this.scene.add(new AmbientLight(0xffffff, 0.08));
    const key = new DirectionalLight(0xfff1e0, 2.6);
    key.position.set(-0.55, 1.0, 0.75);
    this.scene.add(key);
    const fill = new DirectionalLight(0xcfe0ff, 0.55);
    fill.position.set(0.9, 0.1, 0.6);
    this.scene.add(fill);
    const rim = new DirectionalLight(0xffffff, 0.7);
    rim.position.set(0.2, 0.6, -1.0);
    this.scene.add(rim);
  }

  static skinMaterial(): MeshPhysicalMaterial {
    return new MeshPhysicalMaterial({
      color: new Color(0.78, 0.6, 0.52).convertSRGBToLinear(),
      roughness: 0.52,
      metalness: 0,
      clearcoat: 0.08,
      clearcoatRoughness: 0.45,
      sheen: 0.35,
      sheenRoughness: 0.6,
      sheenColor: new Color(1.0, 0.72, 0.64),
      specularIntensity: 0.45,
    });
  }

  /** The viewer's material for one primitive: the skin look, over the per-vertex albedo
   * (COLOR_0: eyes, lips) when the file carries it, else with the file material's own base
   * colour and texture when it is the file's own (not `skin`, not marked `look: "default"`
   * in its extras: a material the mesh named but no library defined); a blended (shell)
   * material stays see-through and does not write depth. */
  static materialFor(loaded: MeshStandardMaterial | undefined, colored: boolean): MeshPhysicalMaterial {
    const material = Viewer.skinMaterial();
    const own = loaded !== undefined && loaded.name !== "skin" && loaded.userData["look"] !== "default";
    if (colored) {
      material.vertexColors = true;
      material.color.setRGB(1, 1, 1);
    } else if (own) {
      material.color.copy(loaded.color);
    } else if (loaded?.map) {
      material.color.setRGB(1, 1, 1); // the skin's baked albedo texture is the colour
    }
    if (loaded !== undefined) {
      if (loaded.map) material.map = loaded.map;
      if (loaded.normalMap) material.normalMap = loaded.normalMap;
      if (loaded.transparent) {
        material.transparent = true;
        material.opacity = loaded.opacity;
        material.depthWrite = false;
      }
    }
    return material;
  }

  /** Replace the shown rig (the previous one is disposed). */
  setAsset(asset: RigAsset): void {
    if (this.asset !== null) {
      this.scene.remove(this.asset.scene);
      this.asset.scene.traverse((o) => {
        const m = o as Mesh;
        if (m.isMesh) {
          m.geometry.dispose();
          (Array.isArray(m.material) ? m.material : [m.material]).forEach((x) => x.dispose());
        }
      });
    }
    // the skin look on every primitive; a file's own colours, textures and transparent shells kept
    const colored = asset.mesh.geometry.getAttribute("color") !== undefined;
    for (const mesh of asset.meshes) {
      const loaded = (Array.isArray(mesh.material) ? mesh.material[0] : mesh.material) as MeshStandardMaterial | undefined;
      mesh.material = Viewer.materialFor(loaded, colored);
      loaded?.dispose();
      mesh.frustumCulled = false;
    }
    this.asset = asset;
    this.driver = new RigDriver(asset);
    this.evaluator = new RigEvaluator(asset.rig);
    const shape = this.driver.defaultShape();
    this.frame.nS = shape.nS;
    this.frame.nT = shape.nT;
    this.frame.mode = this.driver.wrinkles !== null ? "shader" : "morph";
    this.controls = new Float64Array(this.driver.controlMap.names.length);
    this.performanceValues = new Float64Array(this.controls.length);
    this.frame.controls = this.controls;
    this.scene.add(asset.scene);
    this.frameCamera();
    this.invalidate();
  }

  /** Look at the face from the front (+Z), framing the vertices the muscles move (the face; not
   * the jaw's slides, whose fields follow its weights into the neck; the whole mesh when there
   * are none). */
  frameCamera(): void {
    const a = this.asset;
    if (a === null) return;
    a.scene.updateMatrixWorld(true);
    _box.makeEmpty();
    const rest = a.rig.rest;
    for (const m of a.rig.muscles) {
      // the face: where the muscles act (the jaw's slides follow its weights into the neck)
      if (m.name.startsWith("jaw_")) continue;
      for (let i = 0; i < m.indices.length; i++) {
        const v = m.indices[i] as number;
        _box.expandByPoint(_v.set(rest[3 * v] as number, rest[3 * v + 1] as number, rest[3 * v + 2] as number));
      }
    }
    if (_box.isEmpty()) _box.setFromBufferAttribute(a.mesh.geometry.getAttribute("position") as never);
    _box.applyMatrix4(a.mesh.matrixWorld);
    _box.getCenter(_v);
    _box.getSize(_size);
    const radius = Math.max(_size.x, _size.y) * 0.5 * 1.4;
    const dist = radius / Math.tan((this.camera.fov * Math.PI) / 360) / Math.min(1, this.camera.aspect);
    this.camera.position.set(_v.x, _v.y, _box.max.z + dist);
    this.camera.near = dist * 0.05;
    this.camera.far = dist * 20;
    this.camera.updateProjectionMatrix();
    this.orbit.target.copy(_v);
    this.orbit.update();
  }

  setMode(mode: WrinkleMode): void {
    this.frame.mode = mode === "shader" && this.driver?.wrinkles === null ? "morph" : mode;
    this.invalidate();
  }

  /** Set one panel control by name; false if the rig does not know it. */
  setControl(name: string, value: number): boolean {
    const i = this.driver?.controlMap.indexOf(name) ?? -1;
    if (i < 0) return false;
    this.controls[i] = value;
    this.invalidate();
    return true;
  }

  /** Start a performance from its beginning. */
  play(p: Performance): void {
    const map = this.driver?.controlMap;
    this.performance = p;
    this.performanceFrame = p.createFrame();
    this.performanceIndex = Int32Array.from(p.controlNames, (n) => map?.indexOf(n) ?? -1);
    this.playTime = 0;
    this.playing = true;
    this.lastTick = -1;
    this.invalidate();
  }

  stop(): void {
    this.playing = false;
    this.performance = null;
    this.performanceFrame = null;
    this.frame.head = null;
    this.invalidate();
  }

  invalidate(): void {
    this.dirty = true;
  }

  /** CSS pixels on the right covered by the panel: the picture is centred left of them. */
  rightInset = 0;

  resize(): void {
    const w = Math.max(1, this.container.clientWidth);
    const h = Math.max(1, this.container.clientHeight);
    this.renderer.setSize(w, h, false);
    this.camera.aspect = w / h;
    const inset = w > 2.5 * this.rightInset ? this.rightInset : 0;
    if (inset > 0) this.camera.setViewOffset(w, h, inset / 2, 0, w, h);
    else this.camera.clearViewOffset();
    this.camera.updateProjectionMatrix();
    this.invalidate();
  }

  /** One frame: the timed CPU update (timeline sample + rig update, no allocation), then the draw. */
  renderNow(): void {
    const driver = this.driver;
    if (driver !== null) {
      const t0 = performance.now();
      const pf = this.performanceFrame;
      if (pf !== null && this.performance !== null) {
        this.performance.sampleInto(this.playTime, pf);
        const values = this.performanceValues;
        values.fill(0);
        for (let k = 0; k < this.performanceIndex.length; k++) {
          const i = this.performanceIndex[k] as number;
          if (i >= 0) values[i] = (values[i] as number) + (pf.controls[k] as number);
        }
        this.frame.controls = values;
        this.frame.head = pf.head;
        this.applyRegionValues(pf.nS, this.frame.nS);
        this.applyRegionValues(pf.nT, this.frame.nT);
      } else {
        this.frame.controls = this.controls;
      }
      driver.update(this.frame);
      const ms = performance.now() - t0;
      this.updateSum += ms;
      this.frames++;
      this.stats.lastUpdateMs = ms;
      this.updateLog[this.updateLogCount++ % UPDATE_LOG] = ms;
    }
    this.renderer.render(this.scene, this.camera);
    this.stats.frames++;
  }

  /** A performance's n_s / n_t onto the per-region arrays (null keeps the panel's values). */
  private applyRegionValues(v: number | Record<string, number> | null, out: Float64Array): void {
    if (v === null || this.asset === null) return;
    const regions = this.asset.rig.wrinkles;
    for (let r = 0; r < out.length; r++) {
      const x = typeof v === "number" ? v : v[(regions[r] as { name: string }).name];
      if (x !== undefined) out[r] = x;
    }
  }

  private tick(now: number): void {
    if (this.playing && this.performance !== null) {
      if (this.lastTick >= 0) this.playTime += (now - this.lastTick) / 1000;
      if (this.playTime > this.performance.duration) {
        if (this.loop) this.playTime = this.performance.duration > 0 ? this.playTime % this.performance.duration : 0;
        else {
          this.playTime = this.performance.duration;
          this.playing = false;
        }
      }
      this.dirty = true;
    }
    this.lastTick = now;
    if (!this.dirty && !this.options.continuous) return;
    this.dirty = false;
    this.renderNow();
    if (this.statsStart < 0) this.statsStart = now;
    this.statsFrames++;
    const elapsed = now - this.statsStart;
    if (elapsed >= 500) {
      this.stats.fps = (this.statsFrames * 1000) / elapsed;
      this.stats.frameMs = elapsed / this.statsFrames;
      this.stats.updateMs = this.frames > 0 ? this.updateSum / this.frames : 0;
      this.statsStart = now;
      this.statsFrames = 0;
      this.updateSum = 0;
      this.frames = 0;
    }
    this.onFrame?.(this);
  }

  /** Screen position (CSS pixels from the canvas's top left) of a rig point, or null. */
  project(name: string): { x: number; y: number } | null {
    const p = this.pointOf(name);
    if (p === null || this.asset === null) return null;
    this.asset.mesh.updateMatrixWorld(true);
    _v.copy(p).applyMatrix4(this.asset.mesh.matrixWorld).project(this.camera);
    const rect = this.renderer.domElement.getBoundingClientRect();
    return { x: rect.left + ((_v.x + 1) / 2) * rect.width, y: rect.top + ((1 - _v.y) / 2) * rect.height };
  }

  /** A named point at rest: a landmark (when the file carries them), a joint's pivot, or the
   * centroid of a muscle's or region's vertices (weighted by the displacement, so it sits
   * where the muscle acts). */
  pointOf(name: string): Vector3 | null {
    const a = this.asset;
    if (a === null) return null;
    const lm = a.extension.landmarks?.[name];
    if (lm !== undefined) return new Vector3(lm[0], lm[1], lm[2]);
    const rig = a.rig;
    const j = rig.skeleton.names.indexOf(name);
    if (j >= 0) return new Vector3(rig.skeleton.pivots[3 * j], rig.skeleton.pivots[3 * j + 1], rig.skeleton.pivots[3 * j + 2]);
    const m = rig.muscles.find((x) => x.name === name);
    const w = rig.wrinkles.find((x) => x.name === name || `wrinkle_${x.name}` === name);
    const indices = m?.indices ?? w?.indices;
    if (indices === undefined || indices.length === 0) return null;
    const out = new Vector3();
    let total = 0;
    for (let i = 0; i < indices.length; i++) {
      const v = indices[i] as number;
      const weight = m !== undefined ? Math.hypot(m.displacement[3 * i] as number, m.displacement[3 * i + 1] as number, m.displacement[3 * i + 2] as number) : 1;
      out.x += weight * (rig.rest[3 * v] as number);
      out.y += weight * (rig.rest[3 * v + 1] as number);
      out.z += weight * (rig.rest[3 * v + 2] as number);
      total += weight;
    }
    return total > 0 ? out.multiplyScalar(1 / total) : null;
  }
}
