import { spawn, type ChildProcess } from "node:child_process";
import { existsSync } from "node:fs";
import { createServer } from "node:net";
import { fileURLToPath } from "node:url";
import { chromium, type Browser, type Page } from "playwright-core";
import { PNG } from "pngjs";

export const REPO = fileURLToPath(new URL("../../../", import.meta.url));
export const WEB = fileURLToPath(new URL("../../", import.meta.url));
export const CHROMIUM = process.env["SHIWA_CHROMIUM"] ?? "/usr/bin/chromium";
export const STATIC_INDEX = `${REPO}src/shiwa/serve/static/index.html`;
const ARGS = ["--no-sandbox", "--enable-unsafe-swiftshader", "--use-angle=swiftshader", "--disable-background-networking",
  "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-dev-shm-usage"];

/** Why the browser tests cannot run here, or null when they can. */
export function cannotRun(): string | null {
  if (!existsSync(CHROMIUM)) return `no chromium at ${CHROMIUM} (install Debian's chromium, or set SHIWA_CHROMIUM)`;
  if (!existsSync(STATIC_INDEX)) return `the viewer is not built (${STATIC_INDEX} missing): run \`make web\``;
  return null;
}

/** The Python environment the tests render their camera videos with. */
export const PYTHON = `${REPO}.venv/bin/python`;
/** The face landmark model the "send my face" page loads, as `make web` builds it. */
export const FACE_MODEL = `${REPO}src/shiwa/serve/static/track/face_landmarks_detector.tflite`;

/** Why the "send my face" tests (a camera video rendered in Python, tracked by the page)
 * cannot run here, or null when they can. */
export function cannotTrack(): string | null {
  const base = cannotRun();
  if (base !== null) return base;
  if (!existsSync(PYTHON)) return `no Python environment at ${PYTHON} (run: python3 -m uv sync --frozen --all-extras)`;
  if (!existsSync(FACE_MODEL)) return `the face model is not built (${FACE_MODEL} missing): install the track extra and run \`make web\``;
  return null;
}

export interface Image {
  width: number;
  height: number;
  data: Uint8Array;
}

async function freePort(): Promise<number> {
  return new Promise((resolve, reject) => {
    const s = createServer();
    s.once("error", reject);
    s.listen(0, "127.0.0.1", () => {
      const a = s.address();
      const port = typeof a === "object" && a !== null ? a.port : 0;
      s.close(() => resolve(port));
    });
  });
}

/** Starts `shiwa serve` on a free port and a headless chromium (SwiftShader WebGL2). */
export class Harness {
  server: ChildProcess | null = null;
  browser: Browser | null = null;
  url = "";
  serverLog = "";

  /** `chromiumArgs`: more command-line switches for chromium (a fake camera, say) */
  async start(chromiumArgs: readonly string[] = []): Promise<void> {
    const port = await freePort();
    const venv = `${REPO}.venv/bin/shiwa`;
    const [cmd, args] = existsSync(venv) ? [venv, ["serve", "--port", String(port)]] : ["uv", ["run", "--frozen", "shiwa", "serve", "--port", String(port)]];
    const proc = spawn(cmd, args, { cwd: REPO, stdio: ["ignore", "pipe", "pipe"], env: { ...process.env, PYTHONUNBUFFERED: "1" } });
    this.server = proc;
    this.url = await new Promise<string>((resolve, reject) => {
      const timer = setTimeout(() => reject(new Error(`shiwa serve did not start in 240 s:\n${this.serverLog}`)), 240_000);
      const onData = (chunk: Buffer) => {
        this.serverLog += chunk.toString();
        const m = /serving the viewer at (\S+)/.exec(this.serverLog);
        if (m?.[1] !== undefined) {
          clearTimeout(timer);
          resolve(m[1]);
        }
      };
      proc.stdout?.on("data", onData);
      proc.stderr?.on("data", (c: Buffer) => (this.serverLog += c.toString()));
      proc.once("exit", (code) => {
        clearTimeout(timer);
        reject(new Error(`shiwa serve exited with ${code}:\n${this.serverLog}`));
      });
    });
    this.browser = await chromium.launch({ executablePath: CHROMIUM, headless: true, args: [...ARGS, ...chromiumArgs] });
  }

  async stop(): Promise<void> {
    await this.browser?.close();
    this.browser = null;
    if (this.server !== null && this.server.exitCode === null) {
      const exited = new Promise((r) => this.server?.once("exit", r));
      this.server.kill("SIGTERM");
      await exited;
    }
    this.server = null;
  }

  /** A page on the viewer with its console errors collected; waits until the rig is shown. */
  async open(query = "panel=0&overlay=0"): Promise<{ page: Page; errors: string[] }> {
    if (this.browser === null) throw new Error("harness not started");
    const page = await this.browser.newPage({ viewport: { width: 640, height: 480 }, deviceScaleFactor: 1 });
    const errors: string[] = [];
    page.on("console", (m) => {
      if (m.type() === "error") errors.push(m.text());
    });
    page.on("pageerror", (e) => errors.push(e.message));
    // the page is ready when the rig is shown (below), not at its load event: with another page
    // drawing under SwiftShader on two cores, the load event alone took over 30 s
    await page.goto(`${this.url}?${query}`, { waitUntil: "domcontentloaded", timeout: 120_000 });
    await page.waitForFunction(() => {
      const s = (window as unknown as { shiwa?: { ready: boolean; error: string | null } }).shiwa;
      return s !== undefined && (s.ready || s.error !== null);
    }, null, { timeout: 120_000 });
    const error = await page.evaluate(() => (window as unknown as { shiwa: { error: string | null } }).shiwa.error);
    if (error !== null) throw new Error(`the viewer failed to load: ${error}`);
    await settle(page);
    return { page, errors };
  }
}

export async function settle(page: Page, frames = 2): Promise<void> {
  await page.evaluate((n) => (window as unknown as { shiwa: { settle(n: number): Promise<void> } }).shiwa.settle(n), frames);
}

/** The canvas as RGBA pixels. */
export async function snapshot(page: Page): Promise<Image> {
  const png = PNG.sync.read(await page.locator("canvas").screenshot());
  return { width: png.width, height: png.height, data: new Uint8Array(png.data) };
}

export function encodePng(img: Image): Buffer {
  const png = new PNG({ width: img.width, height: img.height });
  png.data = Buffer.from(img.data);
  return PNG.sync.write(png);
}

export function decodePng(buf: Buffer): Image {
  const png = PNG.sync.read(buf);
  return { width: png.width, height: png.height, data: new Uint8Array(png.data) };
}

/** Per-pixel largest channel difference |a - b| (0..255), as a (w * h) array. */
export function difference(a: Image, b: Image): Uint8Array {
  if (a.width !== b.width || a.height !== b.height) throw new Error(`image sizes differ: ${a.width}x${a.height} vs ${b.width}x${b.height}`);
  const out = new Uint8Array(a.width * a.height);
  for (let i = 0; i < out.length; i++) {
    let d = 0;
    for (let c = 0; c < 3; c++) d = Math.max(d, Math.abs((a.data[4 * i + c] as number) - (b.data[4 * i + c] as number)));
    out[i] = d;
  }
  return out;
}

/** Statistics of a difference map inside a box (pixels, clipped to the image). */
export function boxStats(diff: Uint8Array, width: number, box: { x: number; y: number; w: number; h: number }, threshold: number): { mean: number; changed: number; count: number } {
  const height = diff.length / width;
  let sum = 0;
  let changed = 0;
  let count = 0;
  for (let y = Math.max(0, Math.floor(box.y)); y < Math.min(height, Math.ceil(box.y + box.h)); y++) {
    for (let x = Math.max(0, Math.floor(box.x)); x < Math.min(width, Math.ceil(box.x + box.w)); x++) {
      const d = diff[y * width + x] as number;
      sum += d;
      if (d > threshold) changed++;
      count++;
    }
  }
  return { mean: count > 0 ? sum / count : 0, changed, count };
}

/** A difference map as a picture: the reference dimmed, pixels over `level` in red (brighter
 * is larger), smaller differences in yellow. */
export function diffImage(a: Image, diff: Uint8Array, level: number): Image {
  const data = new Uint8Array(a.width * a.height * 4);
  for (let i = 0; i < diff.length; i++) {
    const d = diff[i] as number;
    const g = Math.round(((a.data[4 * i] as number) + (a.data[4 * i + 1] as number) + (a.data[4 * i + 2] as number)) / 9);
    const over = d > level;
    data[4 * i] = over ? Math.min(255, 128 + 2 * d) : d > 2 ? 200 : g;
    data[4 * i + 1] = over ? 0 : d > 2 ? 200 : g;
    data[4 * i + 2] = over ? 0 : g;
    data[4 * i + 3] = 255;
  }
  return { width: a.width, height: a.height, data };
}
