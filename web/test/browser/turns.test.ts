/**
 * The "send my face" page's two calibration buttons in a real browser: headless chromium's
 * fake camera plays shiwa's built-in head at rest, its head turning (face_video.py --turning:
 * yaw and pitch sines, a loop of 6 s). "calibrate: my resting face" takes the rest shape;
 * "then: turn my head slowly" gathers 6 s of the turning face and gives the solver its turn
 * calibration, over the yaw and pitch the video turned through. The buttons' messages reach
 * the status line; the track overlay says the turns are calibrated.
 */
import { execFile } from "node:child_process";
import { promisify } from "node:util";
import { mkdtempSync } from "node:fs";
import { tmpdir } from "node:os";
import { join } from "node:path";
import type { Page } from "playwright-core";
import { afterAll, beforeAll, describe, expect, it } from "vitest";
import { cannotTrack, Harness, PYTHON, REPO } from "./Harness";

interface TurnHookView {
  track: {
    state(): string;
    text(): string;
    error(): string | null;
    stats(): Record<string, number>;
    turns(): { frames: number; yawDeg: number; pitchDeg: number } | null;
  } | null;
}
const call = <T>(page: Page, fn: (s: TurnHookView) => T) => page.evaluate(`(${fn.toString()})(window.shiwa)`) as Promise<T>;

const reason = cannotTrack();

interface TurnVideo {
  fps: number;
  frames: number;
  turn: { yaw: number; pitch: number; period: number };
}

/** The status line's text once it matches `pattern` (or `error`, which ends the wait), within `ms`. */
async function statusMatching(page: Page, pattern: RegExp, error: RegExp, ms: number): Promise<string> {
  const until = Date.now() + ms;
  let text = "";
  while (Date.now() < until) {
    text = (await page.locator("#status").textContent()) ?? "";
    if (pattern.test(text) || error.test(text)) return text;
    await page.waitForTimeout(250);
  }
  return text;
}

describe.skipIf(reason !== null)("the send page's calibration buttons in chromium (fake camera, a turning head)", () => {
  const h = new Harness();
  let video: TurnVideo;
  let page: Page;

  beforeAll(async () => {
    const dir = mkdtempSync(join(tmpdir(), "shiwa-turns-"));
    const file = join(dir, "turning.y4m");
    // rendered asynchronously: a blocked event loop would starve vitest's worker
    const { stdout } = await promisify(execFile)(PYTHON, [`${REPO}web/test/browser/face_video.py`, file, "--fps", "10", "--turning"], { cwd: REPO, maxBuffer: 64 << 20 });
    const out = stdout.trim().split("\n");
    video = JSON.parse(out[out.length - 1] as string) as TurnVideo;
    await h.start(["--use-fake-device-for-media-stream", "--use-fake-ui-for-media-stream", `--use-file-for-fake-video-capture=${file}`]);
    // face=0: track without drawing the page's own face (SwiftShader draws a frame of the rig in
    // most of a second, and the tracker's picture upload waits behind it)
    ({ page } = await h.open("panel=0&face=0&track=1"));
  }, 600_000);
  afterAll(async () => {
    await h.stop();
  });

  it("calibrates on the resting face, then on its turns over the yaw and pitch the head turned", async () => {
    await page.waitForFunction(() => {
      const t = (window as unknown as { shiwa: TurnHookView }).shiwa.track;
      return t !== null && (t.state() === "tracking" || t.state() === "failed");
    }, null, { timeout: 120_000 });
    expect(await call(page, (s) => s.track?.error() ?? null)).toBeNull();
    expect(await call(page, (s) => s.track?.turns() ?? null), "no turn calibration before the button").toBeNull();

    await page.getByRole("button", { name: /my resting face/ }).click();
    const rest = await statusMatching(page, /calibrated on \d+ frames of the resting face/, /expected|failed/, 60_000);
    expect(rest).toMatch(/calibrated on \d+ frames of the resting face/);

    await page.getByRole("button", { name: /turn my head slowly/ }).click();
    expect(await page.locator("#status").textContent()).toMatch(/turn your head slowly/);
    // 6 s of frames, then the calibration; the frames come at the page's tracking rate
    const said = await statusMatching(page, /turn calibration from \d+ frames/, /expected|failed/, 90_000);
    const turns = await call(page, (s) => s.track?.turns() ?? null);
    const stats = await call(page, (s) => s.track?.stats() ?? {});
    const text = await call(page, (s) => s.track?.text() ?? "");
    const line = `status "${said}"; turns ${JSON.stringify(turns)}; video yaw +-${video.turn.yaw} deg, pitch +-${video.turn.pitch} deg; ` +
      `${stats["fps"]?.toFixed(1)} frames/s tracked (SwiftShader)`;
    console.log(line);
    expect(said, line).toMatch(/turn calibration from \d+ frames \(yaw \d+°, pitch \d+°\)/);
    expect(turns, line).not.toBeNull();
    const t = turns as { frames: number; yawDeg: number; pitchDeg: number };
    expect(t.frames, line).toBeGreaterThanOrEqual(12);
    expect(said).toContain(`from ${t.frames} frames`);
    // 6 s of gathering covers the whole loop: the spans are the video's peak to peak, less what
    // the tracking rate's sampling misses of the peaks, plus the tracker's own error
    expect(t.yawDeg, line).toBeGreaterThan(0.6 * 2 * video.turn.yaw);
    expect(t.yawDeg, line).toBeLessThan(1.4 * 2 * video.turn.yaw);
    expect(t.pitchDeg, line).toBeGreaterThan(0.6 * 2 * video.turn.pitch);
    expect(t.pitchDeg, line).toBeLessThan(1.4 * 2 * video.turn.pitch);
    expect(text, line).toContain("turns calibrated");

    // a new resting face ends the turn calibration made on the old one
    await page.getByRole("button", { name: /my resting face/ }).click();
    await page.waitForFunction(() => !/turn calibration from/.test(document.getElementById("status")?.textContent ?? ""), null, { timeout: 60_000 });
    const again = await statusMatching(page, /calibrated on \d+ frames of the resting face/, /expected|failed/, 60_000);
    expect(again).toMatch(/calibrated on \d+ frames/);
    expect(await call(page, (s) => s.track?.turns() ?? null)).toBeNull();
  }, 300_000);
});
