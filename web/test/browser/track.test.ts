/**
 * "Send my face" in a real browser: headless chromium's fake camera plays a video of shiwa's
 * built-in head, rendered by shiwa itself (face_video.py: neutral, the jaw opening, open,
 * closing, looped); the page (`?track=1`) tracks it with MediaPipe's face landmarker from the
 * bundled model, and its points agree with Python's tracker (`shiwa.track.tracker`) on the same
 * pictures. The tracking rate under SwiftShader is logged (not asserted).
 */
import { execFile } from "node:child_process";
import { promisify } from "node:util";
import { existsSync, mkdtempSync, writeFileSync } from "node:fs";
import { tmpdir } from "node:os";
import { join } from "node:path";
import type { Page } from "playwright-core";
import { afterAll, beforeAll, describe, expect, it } from "vitest";
import { cannotRun, Harness, REPO } from "./Harness";

interface TrackHookView {
  ready: boolean;
  error: string | null;
  track: {
    state(): string;
    text(): string;
    error(): string | null;
    stats(): Record<string, number>;
    landmarks(): number[] | null;
    controls(): Record<string, number>;
  } | null;
}
const call = <T>(page: Page, fn: (s: TrackHookView) => T) => page.evaluate(`(${fn.toString()})(window.shiwa)`) as Promise<T>;

const PYTHON = `${REPO}.venv/bin/python`;
const MODEL = `${REPO}src/shiwa/serve/static/track/face_landmarks_detector.tflite`;

function trackReason(): string | null {
  const base = cannotRun();
  if (base !== null) return base;
  if (!existsSync(PYTHON)) return `no Python environment at ${PYTHON} (run: python3 -m uv sync --frozen --all-extras)`;
  if (!existsSync(MODEL)) return `the face model is not built (${MODEL} missing): install the track extra and run \`make web\``;
  return null;
}
const reason = trackReason();

interface Video {
  fps: number;
  period: number;
  frames: number;
  jawOpen: number[];
  closed: number[][] | null;
  open: number[][] | null;
}

/** mean distance (pixels) between the browser's flat points and Python's rows */
function meanDistance(flat: number[], rows: number[][]): number {
  let sum = 0;
  for (let i = 0; i < rows.length; i++) {
    const r = rows[i] as number[];
    sum += Math.hypot((flat[3 * i] as number) - (r[0] as number), (flat[3 * i + 1] as number) - (r[1] as number));
  }
  return sum / rows.length;
}

describe.skipIf(reason !== null)("send my face in chromium (fake camera)", () => {
  const h = new Harness();
  let video: Video;
  let page: Page;
  let errors: string[];

  beforeAll(async () => {
    const dir = mkdtempSync(join(tmpdir(), "shiwa-track-"));
    const file = join(dir, "face.y4m");
    // rendered asynchronously: a blocked event loop would starve vitest's worker
    const { stdout } = await promisify(execFile)(PYTHON, [`${REPO}web/test/browser/face_video.py`, file, "--fps", "10", "--landmarks"], { cwd: REPO, maxBuffer: 64 << 20 });
    const out = stdout.trim().split("\n");
    video = JSON.parse(out[out.length - 1] as string) as Video;
    if (video.closed === null || video.open === null) throw new Error("expected Python's tracker to find the rendered face in the test video, got none");
    await h.start(["--use-fake-device-for-media-stream", "--use-fake-ui-for-media-stream", `--use-file-for-fake-video-capture=${file}`]);
    ({ page, errors } = await h.open("panel=0&track=1"));
  });
  afterAll(async () => {
    await h.stop();
  });

  it("finds the face's 468 points in the camera, where Python's tracker finds them", async () => {
    await page.waitForFunction(() => {
      const t = (window as unknown as { shiwa: TrackHookView }).shiwa.track;
      return t !== null && (t.state() === "tracking" || t.state() === "failed");
    }, null, { timeout: 120_000 });
    expect(await call(page, (s) => s.track?.error() ?? null)).toBeNull();
    // sample the points over more than one loop of the video
    const closed = video.closed as number[][];
    const open = video.open as number[][];
    let bestClosed = Infinity;
    let bestOpen = Infinity;
    let samples = 0;
    const until = Date.now() + 1000 * video.period * 2.5;
    while (Date.now() < until) {
      const p = await call(page, (s) => s.track?.landmarks() ?? null);
      if (p !== null) {
        expect(p.length).toBe(468 * 3);
        samples++;
        bestClosed = Math.min(bestClosed, meanDistance(p, closed));
        bestOpen = Math.min(bestOpen, meanDistance(p, open));
      }
      await page.waitForTimeout(50);
    }
    const stats = await call(page, (s) => s.track?.stats() ?? {});
    const line = `track: ${samples} samples; closest to Python's points: closed ${bestClosed.toFixed(2)} px, open ${bestOpen.toFixed(2)} px; ` +
      `${stats["fps"]?.toFixed(1)} frames/s tracked, landmarks ${stats["detectMs"]?.toFixed(1)} ms (SwiftShader, ${stats["width"]}x${stats["height"]}), found ${stats["found"]} of ${stats["frames"]}`;
    console.log(line);
    const log = process.env["SHIWA_TRACK_LOG"];
    if (log !== undefined) writeFileSync(log, `${JSON.stringify({ samples, bestClosed, bestOpen, stats })}\n`);
    expect(samples).toBeGreaterThan(10);
    // the jaw moves the mouth's points by tens of pixels: agreeing within 3 px with each state
    // means the page saw both the closed and the open face, and tracked them as Python does
    expect(bestClosed, line).toBeLessThan(3);
    expect(bestOpen, line).toBeLessThan(3);
    expect(meanDistance(Array.from(closed.flat()), open), "the open face's points differ from the closed one's").toBeGreaterThan(2);
    expect((stats["found"] ?? 0) / Math.max(1, stats["frames"] ?? 0)).toBeGreaterThan(0.9);
    // the wasm runtime prints its TensorFlow Lite start-up notes ("INFO: ...") to stderr, which
    // reaches the console as errors; anything else is a real error
    const real = errors.filter((e) => !e.startsWith("INFO: "));
    expect(real, real.join("\n")).toEqual([]);
  });
});
