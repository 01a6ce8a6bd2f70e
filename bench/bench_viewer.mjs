// Measures the viewer in headless chromium (SwiftShader): the per-frame CPU update and the
// frame rate. Usage: node bench_viewer.mjs URL SECONDS WEB_DIR CHROMIUM. Prints one JSON line.
import { join } from "node:path";
import { pathToFileURL } from "node:url";

const [url, seconds, webDir, chromiumPath] = process.argv.slice(2);
const { chromium } = await import(pathToFileURL(join(webDir, "node_modules/playwright-core/index.mjs")).href);
const browser = await chromium.launch({
  executablePath: chromiumPath, headless: true,
  args: ["--no-sandbox", "--enable-unsafe-swiftshader", "--use-angle=swiftshader", "--disable-background-networking",
    "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-dev-shm-usage"],
});
try {
  const page = await browser.newPage({ viewport: { width: 800, height: 600 }, deviceScaleFactor: 1 });
  const errors = [];
  page.on("pageerror", (e) => errors.push(e.message));
  page.on("console", (m) => { if (m.type() === "error") errors.push(m.text()); });
  await page.goto(`${url}?panel=0`);
  await page.waitForFunction(() => window.shiwa && (window.shiwa.ready || window.shiwa.error !== null), null, { timeout: 120000 });
  const loadError = await page.evaluate(() => window.shiwa.error);
  if (loadError) throw new Error(loadError);
  const info = await page.evaluate(() => { const i = window.shiwa.info(); return { vertexCount: i.vertexCount, triangles: i.triangles, targets: i.targets.length, regions: i.regions.length, shader: i.shader }; });
  await page.evaluate(() => window.shiwa.setControls({ happiness: 0.6, surprise: 0.5, jaw: 0.3, AU1: 0.4 }));
  await page.evaluate(() => window.shiwa.settle(3));
  const batch = await page.evaluate(() => { window.shiwa.benchUpdate(200); return window.shiwa.benchUpdate(3000); });
  const cpu = await page.evaluate(() => { window.shiwa.benchCpuEvaluate(2); return window.shiwa.benchCpuEvaluate(10); });
  // the live loop: the demo sequence playing, a frame drawn every animation frame
  await page.evaluate(() => window.shiwa.playDemo());
  await page.evaluate(() => window.shiwa.setContinuous(true));
  await page.evaluate(() => window.shiwa.settle(3));
  const before = await page.evaluate(() => ({ t: performance.now(), frames: window.shiwa.stats().frames, logged: window.shiwa.updateLog().length }));
  await page.waitForTimeout(Number(seconds) * 1000);
  const after = await page.evaluate(() => ({ t: performance.now(), frames: window.shiwa.stats().frames, log: window.shiwa.updateLog() }));
  const frames = after.frames - before.frames;
  const log = after.log.slice(Math.max(0, before.logged)).sort((a, b) => a - b);
  const q = (p) => (log.length ? log[Math.min(log.length - 1, Math.floor(p * log.length))] : NaN);
  const mean = log.length ? log.reduce((a, b) => a + b, 0) / log.length : NaN;
  console.log(JSON.stringify({
    ...info,
    update_ms_batch_mean: batch,
    update_ms_frame_mean: mean,
    update_ms_frame_median: q(0.5),
    update_ms_frame_p95: q(0.95),
    cpu_evaluate_ms: cpu,
    fps: (frames * 1000) / (after.t - before.t),
    frames,
    seconds: (after.t - before.t) / 1000,
    console_errors: errors,
  }));
} finally {
  await browser.close();
}
