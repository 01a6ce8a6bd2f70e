/**
 * The viewer in a real browser: Debian's chromium, headless, WebGL2 on SwiftShader, against
 * `shiwa serve` started here. Regenerate the golden image with `npm run golden`.
 */
import { execFileSync } from "node:child_process";
import { createHash } from "node:crypto";
import { existsSync, mkdirSync, readFileSync, writeFileSync } from "node:fs";
import { tmpdir } from "node:os";
import { join } from "node:path";
import type { Page } from "playwright-core";
import { afterAll, beforeAll, describe, expect, it } from "vitest";
import { boxStats, cannotRun, decodePng, diffImage, difference, encodePng, Harness, REPO, settle, snapshot, WEB, type Image } from "./Harness";

interface Hook {
  ready: boolean;
  error: string | null;
  dropped: number;
  setControls(v: Record<string, number>): void;
  preset(name: string): void;
  setShape(v: { nS?: number; nT?: number }): void;
  setMode(m: string): void;
  setFlatShading(on: boolean): void;
  project(name: string): { x: number; y: number } | null;
  info(): { vertexCount: number; muscles: string[]; regions: string[]; presets: string[]; shader: boolean; overfull: number; wrinkleMaps: number; mapsOn: boolean;
    influences: number[]; targets: string[]; timeWeights: number[]; playing: boolean; performance: string | null };
  playDemo(): Promise<void>;
}
/** Run `fn(window.shiwa)` in the page (fn must not use variables from here). */
const hook = (page: Page) => ({
  call: <T>(fn: (s: Hook) => T | Promise<T>) => page.evaluate(`(${fn.toString()})(window.shiwa)`) as Promise<T>,
});

const CANONICAL = join(REPO, "..", "shared", "data", "meshes", "mediapipe-canonical-face");
const reason = cannotRun();
if (reason !== null) console.warn(`browser tests skipped: ${reason}`);
const FRONTALIS = { frontalis_inner_left: 1, frontalis_inner_right: 1, frontalis_outer_left: 1, frontalis_outer_right: 1 };
const BACKGROUND = [29, 32, 36];
const GOLDEN = join(WEB, "test/golden/surprise.png");
const GOLDEN_OUT = join(WEB, "test/golden/out");
/** which rig the golden image shows (the served rig.glb's SHA-256), to explain a mismatch */
const GOLDEN_RIG = join(WEB, "test/golden/surprise.rig.json");
/** golden tolerance: a pixel counts as different above 24 levels; at most 0.5 % may, mean <= 1.5 */
const GOLDEN_TOL = { level: 24, fraction: 0.005, mean: 1.5 };

describe.skipIf(reason !== null)("the viewer in chromium (SwiftShader)", () => {
  const h = new Harness();
  let page: Page;
  let errors: string[];
  let neutral: Image;

  beforeAll(async () => {
    await h.start();
    ({ page, errors } = await h.open());
    neutral = await snapshot(page);
  });
  afterAll(async () => {
    await h.stop();
  });

  async function show(controls: Record<string, number>): Promise<Image> {
    await page.evaluate((c) => (window as unknown as { shiwa: Hook }).shiwa.setControls(c), controls);
    await settle(page);
    return snapshot(page);
  }

  it("loads the built-in head with no console errors, the GPU wrinkle path on", async () => {
    const info = await hook(page).call((s) => s.info());
    expect(info.vertexCount).toBeGreaterThan(1000);
    expect(info.muscles).toContain("frontalis_inner_left");
    expect(info.regions.length).toBeGreaterThan(0);
    expect(info.presets).toEqual(expect.arrayContaining(["happiness", "sadness", "surprise", "anger", "fear", "disgust"]));
    expect(info.shader).toBe(true);
    expect(info.overfull).toBe(0);
    expect(info.wrinkleMaps).toBeGreaterThan(0); // the built-in head has UVs: its folds shade from the baked maps
    expect(info.mapsOn).toBe(true);
    expect(errors).toEqual([]);
  });

  it("draws the head: the middle of the picture is not background", () => {
    const { width, height, data } = neutral;
    let face = 0;
    let total = 0;
    for (let y = Math.floor(height * 0.35); y < height * 0.65; y++) {
      for (let x = Math.floor(width * 0.42); x < width * 0.58; x++) {
        const i = 4 * (y * width + x);
        const d = Math.max(...[0, 1, 2].map((c) => Math.abs((data[i + c] as number) - (BACKGROUND[c] as number))));
        if (d > 12) face++;
        total++;
      }
    }
    expect(face / total).toBeGreaterThan(0.95);
    // and the corners are background
    const corner = 4 * (5 * width + 5);
    expect(Math.abs((data[corner] as number) - (BACKGROUND[0] as number))).toBeLessThanOrEqual(3);
  });

  it("raising the frontalis changes the forehead and leaves the chin alone", async () => {
    const forehead = await hook(page).call((s) => s.project("frontalis_inner_left"));
    const foreheadR = await hook(page).call((s) => s.project("frontalis_inner_right"));
    const chin = await hook(page).call((s) => s.project("mentalis"));
    if (forehead === null || foreheadR === null || chin === null) throw new Error("expected screen positions for frontalis and mentalis");
    expect(forehead.y).toBeLessThan(chin.y - 60);
    const raised = await show(FRONTALIS);
    const diff = difference(neutral, raised);
    const fx = Math.min(forehead.x, foreheadR.x) - 20;
    const fw = Math.abs(foreheadR.x - forehead.x) + 40;
    const top = boxStats(diff, neutral.width, { x: fx, y: forehead.y - 25, w: fw, h: 50 }, 6);
    const bottom = boxStats(diff, neutral.width, { x: chin.x - 25, y: chin.y - 15, w: 50, h: 30 }, 6);
    expect(top.changed / top.count, `forehead ${JSON.stringify(top)}`).toBeGreaterThan(0.1);
    expect(bottom.changed, `chin ${JSON.stringify(bottom)}`).toBe(0);
    expect(bottom.mean).toBeLessThan(0.5);
    await show({});
  });

  it("open eyes show their pupils (the file's vertex colours), closed lids cover them with skin", async () => {
    /** mean of the three channels over a 3x3 box about a point */
    const level = (img: Image, p: { x: number; y: number }) => {
      let sum = 0;
      for (let dy = -1; dy <= 1; dy++) {
        for (let dx = -1; dx <= 1; dx++) {
          const i = 4 * ((Math.round(p.y) + dy) * img.width + Math.round(p.x) + dx);
          sum += (img.data[i] as number) + (img.data[i + 1] as number) + (img.data[i + 2] as number);
        }
      }
      return sum / 27;
    };
    for (const side of ["left", "right"]) {
      const eye = await page.evaluate((n) => (window as unknown as { shiwa: Hook }).shiwa.project(n), `eye_center_${side}`);
      if (eye === null) throw new Error(`no screen position for eye_center_${side} (SHIWA_rig.landmarks)`);
      const open = level(neutral, eye);
      const closed = level(await show({ eyeBlinkLeft: 1, eyeBlinkRight: 1 }), eye);
      expect(open, `pupil ${side}`).toBeLessThan(70);
      expect(closed - open, `lid over the pupil ${side}`).toBeGreaterThan(60);
    }
    await show({});
  });

  it("n_s is live: a different fold profile changes the raised forehead", async () => {
    const forehead = await hook(page).call((s) => s.project("frontalis_inner_left"));
    if (forehead === null) throw new Error("no forehead position");
    const a = await show(FRONTALIS);
    await page.evaluate(() => (window as unknown as { shiwa: Hook }).shiwa.setShape({ nS: 4 }));
    await settle(page);
    const b = await snapshot(page);
    await page.evaluate(() => (window as unknown as { shiwa: Hook }).shiwa.setMode("off"));
    await settle(page);
    const off = await snapshot(page);
    await page.evaluate(() => {
      const s = (window as unknown as { shiwa: Hook }).shiwa;
      s.setMode("shader");
      s.setShape({ nS: 0 });
    });
    const box = { x: forehead.x - 60, y: forehead.y - 40, w: 120, h: 80 };
    expect(boxStats(difference(a, b), a.width, box, 4).changed).toBeGreaterThan(20);
    // n_t is live too: halfway through the brow raise, a different timing weight
    const half = Object.fromEntries(Object.keys(FRONTALIS).map((k) => [k, 0.5]));
    const early = await show(half);
    await page.evaluate(() => (window as unknown as { shiwa: Hook }).shiwa.setShape({ nT: 6 }));
    await settle(page);
    const late = await snapshot(page);
    await page.evaluate(() => (window as unknown as { shiwa: Hook }).shiwa.setShape({ nT: 0 }));
    expect(boxStats(difference(early, late), a.width, box, 4).changed).toBeGreaterThan(20);
    expect(boxStats(difference(a, off), a.width, box, 4).changed).toBeGreaterThan(20);
    const influences = await hook(page).call((s) => s.info());
    // the shader path leaves the baked wrinkle morph targets at 0 (never applied twice)
    influences.targets.forEach((t, i) => {
      if (t.startsWith("wrinkle_")) expect(influences.influences[i], t).toBe(0);
    });
    await show({});
  });

  it("the shader's wrinkles match the exported wrinkle morph targets at the default n_s", async () => {
    // Same geometry two ways: the vertex shader's homotopy (live n_s) and the baked targets,
    // flat shaded (normals from the drawn triangles) so that only the geometry shows.
    await page.evaluate(() => (window as unknown as { shiwa: Hook }).shiwa.setFlatShading(true));
    const shader = await show({ surprise: 1 });
    await page.evaluate(() => (window as unknown as { shiwa: Hook }).shiwa.setMode("morph"));
    const morph = await show({ surprise: 1 });
    await page.evaluate(() => (window as unknown as { shiwa: Hook }).shiwa.setMode("off"));
    const off = await show({ surprise: 1 });
    await page.evaluate(() => {
      const s = (window as unknown as { shiwa: Hook }).shiwa;
      s.setMode("shader");
      s.setFlatShading(false);
    });
    const all = { x: 0, y: 0, w: shader.width, h: shader.height };
    const same = boxStats(difference(shader, morph), shader.width, all, 8);
    const other = boxStats(difference(shader, off), shader.width, all, 8);
    expect(other.changed, "wrinkles on vs off").toBeGreaterThan(200);
    expect(same.changed, `shader vs morph ${JSON.stringify(same)}`).toBeLessThan(Math.max(20, other.changed / 50));
    expect(same.mean).toBeLessThan(0.2);
    await show({});
  });

  it("the panel offers the presets, region groups and wrinkle settings, and its sliders drive the rig", async () => {
    const { page: p2, errors: e2 } = await h.open("overlay=0");
    try {
      const text = await p2.locator("#panel").innerText();
      for (const word of ["happiness", "sadness", "surprise", "fear", "anger", "disgust", "Forehead and brows", "Eyes", "Mouth and jaw", "Wrinkles", "Timeline", "send my face (webcam)"]) {
        expect(text, word).toContain(word);
      }
      const input = p2.getByRole("textbox", { name: "happiness", exact: true });
      await input.fill("1");
      await input.press("Enter");
      await settle(p2);
      const info = await p2.evaluate(() => (window as unknown as { shiwa: Hook }).shiwa.info());
      const smile = info.targets.indexOf("zygomaticus_major_left");
      expect(info.influences[smile]).toBeGreaterThan(0.3);
      expect(e2).toEqual([]);
    } finally {
      await p2.close();
    }
  });

  it("each emotion preset renders and changes the face", async () => {
    const presets = (await hook(page).call((s) => s.info())).presets;
    expect(presets.length).toBe(6);
    for (const p of presets) {
      const img = await show({ [p]: 1 });
      const d = boxStats(difference(neutral, img), img.width, { x: 0, y: 0, w: img.width, h: img.height }, 6);
      expect(d.changed, p).toBeGreaterThan(400);
      const info = await hook(page).call((s) => s.info());
      expect(info.influences.some((x) => x > 0), p).toBe(true);
    }
    expect(errors).toEqual([]);
    await show({});
  });

  it("matches the golden image of 'surprise' within tolerance", async () => {
    const img = await show({ surprise: 1 });
    await show({});
    const rig = createHash("sha256").update(Buffer.from(await (await fetch(`${h.url}rig.glb`)).arrayBuffer())).digest("hex");
    if (process.env["SHIWA_UPDATE_GOLDEN"] === "1") {
      writeFileSync(GOLDEN, encodePng(img));
      writeFileSync(GOLDEN_RIG, `${JSON.stringify({ rigSha256: rig }, null, 2)}\n`);
      console.warn(`wrote ${GOLDEN}`);
      return;
    }
    if (!existsSync(GOLDEN)) throw new Error(`no golden image at ${GOLDEN}: run \`npm run golden\` in web/ and look at it`);
    const golden = decodePng(readFileSync(GOLDEN));
    const diff = difference(golden, img);
    const s = boxStats(diff, img.width, { x: 0, y: 0, w: img.width, h: img.height }, GOLDEN_TOL.level);
    const ok = s.changed / s.count <= GOLDEN_TOL.fraction && s.mean <= GOLDEN_TOL.mean;
    if (!ok) {
      mkdirSync(GOLDEN_OUT, { recursive: true });
      writeFileSync(join(GOLDEN_OUT, "surprise.actual.png"), encodePng(img));
      writeFileSync(join(GOLDEN_OUT, "surprise.diff.png"), encodePng(diffImage(golden, diff, GOLDEN_TOL.level)));
    }
    const goldenRig = existsSync(GOLDEN_RIG) ? (JSON.parse(readFileSync(GOLDEN_RIG, "utf-8")) as { rigSha256?: string }).rigSha256 : undefined;
    const why = goldenRig !== undefined && goldenRig !== rig
      ? " The served rig differs from the one the golden image was made with: if the head or the rig changed on purpose, regenerate it (`make web && cd web && npm run golden`) and look at it."
      : "";
    expect(ok, `golden mismatch (${s.changed} of ${s.count} pixels > ${GOLDEN_TOL.level}, mean ${s.mean.toFixed(2)}); see ${GOLDEN_OUT}.${why}`).toBe(true);
  });

  it("plays the demo timeline", async () => {
    await hook(page).call((s) => s.playDemo());
    await page.waitForFunction(() => (window as unknown as { shiwa: Hook }).shiwa.info().influences.some((x) => x > 0.05), null, { timeout: 30_000 });
    const info = await hook(page).call((s) => s.info());
    expect(info.performance).toBe("demo");
    expect(info.playing).toBe(true);
    await show({});
    expect((await hook(page).call((s) => s.info())).playing).toBe(false);
  });

  async function dropGlb(path: string, name: string, count: number): Promise<void> {
    const data = readFileSync(path).toString("base64");
    await page.evaluate(([b64, n]) => {
      const bytes = Uint8Array.from(atob(b64 as string), (c) => c.charCodeAt(0));
      const dt = new DataTransfer();
      dt.items.add(new File([bytes], n as string, { type: "model/gltf-binary" }));
      window.dispatchEvent(new DragEvent("drop", { dataTransfer: dt, bubbles: true, cancelable: true }));
    }, [data, name]);
    await page.waitForFunction((k) => (window as unknown as { shiwa: Hook }).shiwa.dropped === k || (window as unknown as { shiwa: Hook }).shiwa.error !== null, count, { timeout: 30_000 });
    expect(await page.evaluate(() => (window as unknown as { shiwa: Hook }).shiwa.error)).toBeNull();
  }

  it.skipIf(!existsSync(join(CANONICAL, "canonical_face_model.obj")))("a dropped .glb of the canonical face (shiwa export --mesh) loads and moves", async () => {
    const out = join(tmpdir(), `shiwa-canonical-${process.pid}.glb`);
    const shiwa = existsSync(join(REPO, ".venv/bin/shiwa")) ? join(REPO, ".venv/bin/shiwa") : "shiwa";
    execFileSync(shiwa, ["export", "--out", out, "--mesh", join(CANONICAL, "canonical_face_model.obj"), "--landmarks", join(CANONICAL, "landmarks.json")], { cwd: REPO, stdio: "pipe" });
    const before = await hook(page).call((s) => s.dropped);
    await dropGlb(out, "canonical.glb", before + 1);
    const info = await hook(page).call((s) => s.info());
    expect(info.vertexCount).toBeGreaterThanOrEqual(468);
    // every actuators.MUSCLES field but the tongue's (the canonical face has none)
    const python = existsSync(join(REPO, ".venv/bin/python")) ? join(REPO, ".venv/bin/python") : "python3";
    const muscles = Number(execFileSync(python, ["-c", "from shiwa.runtime.actuators import MUSCLES; print(len(MUSCLES))"], { cwd: REPO }).toString().trim());
    expect(info.muscles.length).toBe(muscles - 1);
    expect(info.regions.length).toBeGreaterThan(0);
    const rest = await snapshot(page);
    const raised = await show(FRONTALIS);
    const forehead = await hook(page).call((s) => s.project("frontalis_inner_left"));
    if (forehead === null) throw new Error("no forehead position on the canonical face");
    expect(boxStats(difference(rest, raised), rest.width, { x: forehead.x - 40, y: forehead.y - 30, w: 80, h: 60 }, 6).changed).toBeGreaterThan(50);
    expect(errors).toEqual([]);
    await show({});
  });

  it("a dropped .glb from another mesh loads, dropped CSV and JSON captures play", async () => {
    const dir = join(tmpdir(), `shiwa-drop-${process.pid}`);
    mkdirSync(dir, { recursive: true });
    const glb = join(dir, "grid.glb");
    const python = existsSync(join(REPO, ".venv/bin/python")) ? join(REPO, ".venv/bin/python") : "python3";
    execFileSync(python, ["-c", `from shiwa.export.testvectors import synthetic_runtime\nfrom shiwa.export.gltf import export_gltf\nexport_gltf(synthetic_runtime(), ${JSON.stringify(glb)})`], { cwd: REPO });
    const before = await hook(page).call((s) => s.dropped);
    await dropGlb(glb, "grid.glb", before + 1);
    const info = await hook(page).call((s) => s.info());
    expect(info.vertexCount).toBe(63);
    expect(info.regions).toEqual(["forehead", "brow_left", "cheek_right"]);
    await settle(page);
    const img = await snapshot(page);
    const middle = 4 * ((img.height >> 1) * img.width + (img.width >> 1));
    expect(Math.abs((img.data[middle] as number) - (BACKGROUND[0] as number))).toBeGreaterThan(12);
    await page.evaluate(() => {
      const dt = new DataTransfer();
      dt.items.add(new File(["time,frontalis_inner_left\n0,0\n1,1\n2,0\n"], "take.csv", { type: "text/csv" }));
      window.dispatchEvent(new DragEvent("drop", { dataTransfer: dt, bubbles: true, cancelable: true }));
    });
    await page.waitForFunction((k) => (window as unknown as { shiwa: Hook }).shiwa.dropped === k, before + 2, { timeout: 30_000 });
    expect((await hook(page).call((s) => s.info())).performance).toBe("take.csv");
    await page.evaluate(() => {
      const dt = new DataTransfer();
      dt.items.add(new File([JSON.stringify({ fps: 10, frames: [{ AU1: 0 }, { AU1: 1 }, { AU1: 0 }] })], "take.json", { type: "application/json" }));
      window.dispatchEvent(new DragEvent("drop", { dataTransfer: dt, bubbles: true, cancelable: true }));
    });
    await page.waitForFunction((k) => (window as unknown as { shiwa: Hook }).shiwa.dropped === k, before + 3, { timeout: 30_000 });
    expect((await hook(page).call((s) => s.info())).performance).toBe("take.json");
    // a file that is not a rig: a clear message on the page, the shown rig stays
    await page.evaluate(() => {
      const dt = new DataTransfer();
      dt.items.add(new File(["hello"], "notes.glb"));
      window.dispatchEvent(new DragEvent("drop", { dataTransfer: dt, bubbles: true, cancelable: true }));
    });
    await page.waitForFunction(() => (window as unknown as { shiwa: Hook }).shiwa.error !== null, null, { timeout: 30_000 });
    expect(await page.evaluate(() => (window as unknown as { shiwa: Hook }).shiwa.error)).toMatch(/expected a binary glTF/);
    expect((await hook(page).call((s) => s.info())).vertexCount).toBe(63);
    expect(errors).toEqual([]);
  });
});
