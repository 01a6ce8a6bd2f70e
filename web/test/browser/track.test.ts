/**
 * "Send my face" in a real browser: headless chromium's fake camera plays a video of shiwa's
 * built-in head, rendered by shiwa itself (face_video.py: neutral, the jaw opening, open,
 * closing, looped); the page (`?track=1`) tracks it with MediaPipe's face models from the
 * wheel, and its points agree with Python's tracker (`shiwa.track.tracker`) on the same
 * pictures; its iris points agree with Python's (the face looks to its left for a while), its
 * solver reads that look, and jawOpen higher on the open face than on the closed one; a viewer in
 * the room the page sends to plays the stream. The rates under SwiftShader are logged (not
 * asserted).
 */
import { execFile } from "node:child_process";
import { promisify } from "node:util";
import { mkdtempSync, writeFileSync } from "node:fs";
import { tmpdir } from "node:os";
import { join } from "node:path";
import type { Page } from "playwright-core";
import { afterAll, beforeAll, describe, expect, it } from "vitest";
import { cannotTrack, Harness, PYTHON, REPO } from "./Harness";

interface TrackHookView {
  ready: boolean;
  error: string | null;
  stats(): { fps: number };
  live: { state(): string; stats(): Record<string, number> } | null;
  track: {
    sample(): { frame: number; points: number[]; irises: number[] | null; controls: Record<string, number> } | null;
    state(): string;
    text(): string;
    error(): string | null;
    stats(): Record<string, number>;
    landmarks(): number[] | null;
    controls(): Record<string, number>;
  } | null;
}
const call = <T>(page: Page, fn: (s: TrackHookView) => T) => page.evaluate(`(${fn.toString()})(window.shiwa)`) as Promise<T>;

const SHIWA = `${REPO}.venv/bin/shiwa`;
process.env["SHIWA_SECRET"] ??= "browser-test-secret-0123456789";
const reason = cannotTrack();

interface Video {
  fps: number;
  period: number;
  frames: number;
  jawOpen: number[];
  gaze: number[];
  look: Record<string, number>;
  closed: number[][] | null;
  open: number[][] | null;
  closed_irises: number[][] | null;
  looking_irises: number[][] | null;
}

/** mean distance (pixels) between the two iris centres of the browser's 10 flat iris points
 * and Python's 10 rows (the centres are each iris's first point) */
function irisDistance(flat: number[], rows: number[][]): number {
  let sum = 0;
  for (const i of [0, 5]) {
    const r = rows[i] as number[];
    sum += Math.hypot((flat[3 * i] as number) - (r[0] as number), (flat[3 * i + 1] as number) - (r[1] as number));
  }
  return sum / 2;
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
  let room: { room: string; sender_token: string; viewer_token: string };

  beforeAll(async () => {
    const dir = mkdtempSync(join(tmpdir(), "shiwa-track-"));
    const file = join(dir, "face.y4m");
    // rendered asynchronously: a blocked event loop would starve vitest's worker
    const { stdout } = await promisify(execFile)(PYTHON, [`${REPO}web/test/browser/face_video.py`, file, "--fps", "10", "--landmarks"], { cwd: REPO, maxBuffer: 64 << 20 });
    const out = stdout.trim().split("\n");
    video = JSON.parse(out[out.length - 1] as string) as Video;
    if (video.closed === null || video.open === null || video.closed_irises === null || video.looking_irises === null) {
      throw new Error("expected Python's tracker to find the rendered face and its irises in the test video, got none");
    }
    await h.start(["--use-fake-device-for-media-stream", "--use-fake-ui-for-media-stream", `--use-file-for-fake-video-capture=${file}`]);
    const made = await promisify(execFile)(SHIWA, ["room", "create", "--json", "--url", h.url], { cwd: REPO, env: process.env });
    room = JSON.parse(made.stdout) as typeof room;
    // face=0: the page tracks and sends without drawing its own face. Under SwiftShader a drawn
    // frame of the rig takes most of a second, and MediaPipe's picture upload waits behind it in
    // the one GPU process; on a real GPU both take milliseconds
    ({ page, errors } = await h.open(`panel=0&face=0&track=1&room=${room.room}&token=${room.sender_token}`));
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

  it("finds the irises where Python's tracker does, and reads the face's look to its left", async () => {
    const straight = video.closed_irises as number[][];
    const looking = video.looking_irises as number[][];
    const shift = irisDistance(straight.flat(), looking);
    const read: { straight: Record<string, number[]>; looking: Record<string, number[]> } = { straight: {}, looking: {} };
    const names = [...Object.keys(video.look), "eyeLookInLeft", "eyeLookOutRight"];
    let best = { straight: Infinity, looking: Infinity };
    let withIris = 0;
    let last = -1;
    const until = Date.now() + 1000 * video.period * 3;
    while (Date.now() < until) {
      const s = await call(page, (x) => x.track?.sample() ?? null);
      if (s !== null && s.frame !== last && s.irises !== null) {
        last = s.frame;
        withIris++;
        expect(s.irises.length).toBe(30);
        const ds = irisDistance(s.irises, straight);
        const dl = irisDistance(s.irises, looking);
        best = { straight: Math.min(best.straight, ds), looking: Math.min(best.looking, dl) };
        // frames of the closed face (not the jaw's), held straight or looking, by which of
        // Python's irises they are nearer; the smoothed gaze lags a frame or two, so only
        // frames well inside either state are read
        if (meanDistance(s.points, video.closed as number[][]) < 3 && Math.min(ds, dl) < shift / 3) {
          const into = ds < dl ? read.straight : read.looking;
          for (const n of names) (into[n] ??= []).push(s.controls[n] ?? NaN);
        }
      }
      await page.waitForTimeout(40);
    }
    const mean = (a: number[] | undefined) => (a === undefined ? NaN : a.reduce((x, y) => x + y, 0) / Math.max(1, a.length));
    const stats = await call(page, (s) => s.track?.stats() ?? {});
    const line = `irises: ${withIris} frames with irises (of ${stats["found"]} found); the look moves them ${shift.toFixed(1)} px; ` +
      `closest to Python's: straight ${best.straight.toFixed(2)} px, looking ${best.looking.toFixed(2)} px; ` +
      names.map((n) => `${n} ${mean(read.straight[n]).toFixed(2)} -> ${mean(read.looking[n]).toFixed(2)}`).join(", ") +
      ` (${read.straight[names[0] as string]?.length ?? 0} straight, ${read.looking[names[0] as string]?.length ?? 0} looking frames)`;
    console.log(line);
    expect(withIris, line).toBeGreaterThan(10);
    expect(shift, "the look moves Python's iris centres").toBeGreaterThan(4);
    // the page's iris model is MediaPipe's iris graph's, Python's the face mesh's own iris
    // refinement: two models, which agree to 1.3 px looking straight and 2.7 px looking aside
    // (of an 8.5 px look) here; within 40 % of the look's shift, the page sees where the irises are
    expect(best.straight, line).toBeLessThan(shift / 2.5);
    expect(best.looking, line).toBeLessThan(shift / 2.5);
    expect(read.straight[names[0] as string]?.length ?? 0, line).toBeGreaterThan(2);
    expect(read.looking[names[0] as string]?.length ?? 0, line).toBeGreaterThan(2);
    for (const n of Object.keys(video.look)) {
      expect(mean(read.looking[n]) - mean(read.straight[n]), `${n}: ${line}`).toBeGreaterThan(0.3);
    }
    // and not read as the opposite look
    for (const n of ["eyeLookInLeft", "eyeLookOutRight"]) expect(mean(read.looking[n]), `${n}: ${line}`).toBeLessThan(0.15);
  }, 120_000);

  it("reads jawOpen higher on the open face than on the closed one", async () => {
    const closed = video.closed as number[][];
    const open = video.open as number[][];
    const jaw: { closed: number[]; open: number[] } = { closed: [], open: [] };
    let last = -1;
    const until = Date.now() + 1000 * video.period * 3;
    while (Date.now() < until) {
      const s = await call(page, (x) => x.track?.sample() ?? null);
      if (s !== null && s.frame !== last) {
        last = s.frame;
        const dc = meanDistance(s.points, closed);
        const dopen = meanDistance(s.points, open);
        const value = s.controls["jawOpen"];
        if (value === undefined) throw new Error(`expected the solver to read jawOpen, got ${Object.keys(s.controls).join(", ")}`);
        // frames held closed or open (not the ramps), by which of Python's points they match
        if (Math.min(dc, dopen) < 3) (dc < dopen ? jaw.closed : jaw.open).push(value);
      }
      await page.waitForTimeout(40);
    }
    const mean = (a: number[]) => a.reduce((x, y) => x + y, 0) / Math.max(1, a.length);
    const stats = await call(page, (s) => s.track?.stats() ?? {});
    const line = `jawOpen: closed ${mean(jaw.closed).toFixed(3)} (${jaw.closed.length} frames), open ${mean(jaw.open).toFixed(3)} (${jaw.open.length} frames); ` +
      `${stats["fps"]?.toFixed(1)} frames/s tracked and solved (landmarks ${stats["detectMs"]?.toFixed(1)} ms, solve ${stats["solveMs"]?.toFixed(2)} ms) (SwiftShader)`;
    console.log(line);
    const log = process.env["SHIWA_TRACK_LOG"];
    if (log !== undefined) writeFileSync(log, `${JSON.stringify({ jaw: { closed: mean(jaw.closed), open: mean(jaw.open), n: [jaw.closed.length, jaw.open.length] }, stats })}\n`, { flag: "a" });
    expect(jaw.closed.length, line).toBeGreaterThan(2);
    expect(jaw.open.length, line).toBeGreaterThan(2);
    expect(mean(jaw.open) - mean(jaw.closed), line).toBeGreaterThan(0.25);
    expect(stats["sent"] ?? 0, "frames sent to the room").toBeGreaterThan(0);
  }, 120_000);

  it("the turn button on a face that does not turn says what the calibration needs", async () => {
    // the video's head holds still: 6 s of it span no turn, and the page says so (turns.test.ts
    // calibrates a turning head)
    await page.getByRole("button", { name: /turn my head slowly/ }).click();
    const until = Date.now() + 90_000;
    let text = "";
    while (Date.now() < until) {
      text = (await page.locator("#status").textContent()) ?? "";
      if (/turn calibration: expected/.test(text) || /turn calibration from/.test(text)) break;
      await page.waitForTimeout(250);
    }
    expect(text).toMatch(/turn calibration: expected at least 12 frames of the resting face with the head turning 6 degrees or more/);
    expect(await call(page, (s) => (s.track as unknown as { turns(): unknown }).turns())).toBeNull();
    expect(await page.getByRole("button", { name: /turn my head slowly/ }).isEnabled()).toBe(true);
  }, 120_000);

  it("a viewer in the room plays the face the page sends", async (ctx) => {
    const { page: watcher } = await h.open(`panel=0&overlay=0&room=${room.room}&token=${room.viewer_token}`);
    // the watcher's drawing and the page's tracking share SwiftShader's two cores: the stream
    // slows to a frame a second or so, which the viewer must still call live
    const until = Date.now() + 150_000;
    let got: Record<string, number> = {};
    let state = "";
    while (Date.now() < until) {
      state = await call(watcher, (s) => s.live?.state() ?? "none");
      got = await call(watcher, (s) => s.live?.stats() ?? {});
      if (state === "live" && (got["frames"] ?? 0) > 5) break;
      await watcher.waitForTimeout(1000);
    }
    const sender = await call(page, (s) => s.track?.stats() ?? {});
    const line = `watcher ${state}, ${JSON.stringify(got)}; sender ${JSON.stringify(sender)}`;
    console.log(line);
    // a machine too slow to track and draw at once sends under a frame every 2 s, which no
    // viewer would call live: that says nothing of the relay or the viewer, so the case cannot run
    if (state !== "live" && (sender["fps"] ?? 0) < 0.5) {
      await watcher.close();
      ctx.skip(`the page tracked ${(sender["fps"] ?? 0).toFixed(2)} frames/s with a viewer drawing beside it (SwiftShader on this machine): too slow for a live stream`);
    }
    expect(state, line).toBe("live");
    expect(got["frames"], line).toBeGreaterThan(5);
    await watcher.close();
  }, 360_000); // the browser suites share two cores under SwiftShader: loading the rig can take minutes
});
