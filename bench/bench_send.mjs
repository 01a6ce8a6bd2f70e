// Measures "send my face" in headless chromium (SwiftShader) with a fake camera playing a y4m
// file: the tracked frames per second, the landmark and solve times, and the face's drawn
// frames per second, with the face redrawn after every reading and without (?face=0).
// Usage: node bench_send.mjs URL SECONDS WEB_DIR CHROMIUM VIDEO. Prints one JSON line.
import { join } from "node:path";
import { pathToFileURL } from "node:url";

const [url, seconds, webDir, chromiumPath, video] = process.argv.slice(2);
const { chromium } = await import(pathToFileURL(join(webDir, "node_modules/playwright-core/index.mjs")).href);
const browser = await chromium.launch({
  executablePath: chromiumPath, headless: true,
  args: ["--no-sandbox", "--enable-unsafe-swiftshader", "--use-angle=swiftshader", "--disable-background-networking",
    "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-dev-shm-usage",
    "--use-fake-device-for-media-stream", "--use-fake-ui-for-media-stream", `--use-file-for-fake-video-capture=${video}`],
});

async function measure(query) {
  const page = await browser.newPage({ viewport: { width: 800, height: 600 }, deviceScaleFactor: 1 });
  try {
    await page.goto(`${url}?${query}`);
    await page.waitForFunction(() => window.shiwa && (window.shiwa.ready || window.shiwa.error !== null), null, { timeout: 180000 });
    await page.waitForFunction(() => ["tracking", "failed"].includes(window.shiwa.track?.state()), null, { timeout: 180000 });
    const failed = await page.evaluate(() => window.shiwa.track.error());
    if (failed) throw new Error(failed);
    await page.waitForTimeout(2000); // past the start-up
    const before = await page.evaluate(() => ({ t: performance.now(), s: window.shiwa.track.stats(), drawn: window.shiwa.stats().frames }));
    await page.waitForTimeout(Number(seconds) * 1000);
    const after = await page.evaluate(() => ({ t: performance.now(), s: window.shiwa.track.stats(), drawn: window.shiwa.stats().frames }));
    const dt = (after.t - before.t) / 1000;
    return {
      tracked_fps: (after.s.frames - before.s.frames) / dt,
      found_share: (after.s.found - before.s.found) / Math.max(1, after.s.frames - before.s.frames),
      drawn_fps: (after.drawn - before.drawn) / dt,
      landmarks_ms: after.s.detectMs,
      solve_ms: after.s.solveMs,
      detector_runs: after.s.detections - before.s.detections,
      seconds: dt,
    };
  } finally {
    await page.close();
  }
}

try {
  const shown = await measure("panel=0&track=1");
  const bare = await measure("panel=0&track=1&face=0");
  console.log(JSON.stringify({ shown, bare }));
} finally {
  await browser.close();
}
