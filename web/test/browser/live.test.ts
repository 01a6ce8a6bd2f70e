/**
 * The live link in a real browser: headless chromium joins a room as a viewer, a test sender
 * (`shiwa send`, looping a capture of AU1 + AU2) raises the brows, the forehead's pixels change
 * while the chin's stay; stopping the sender shows the stalled state.
 */
import { execFileSync, spawn, type ChildProcess } from "node:child_process";
import { existsSync, mkdtempSync, writeFileSync } from "node:fs";
import { tmpdir } from "node:os";
import { join } from "node:path";
import type { Page } from "playwright-core";
import { afterAll, beforeAll, describe, expect, it } from "vitest";
import { boxStats, cannotRun, difference, encodePng, Harness, REPO, settle, snapshot, type Image } from "./Harness";

interface LiveHookView {
  ready: boolean;
  project(name: string): { x: number; y: number } | null;
  live: { role: string; state(): string; text(): string; stats(): Record<string, number> } | null;
}
const call = <T>(page: Page, fn: (s: LiveHookView) => T) => page.evaluate(`(${fn.toString()})(window.shiwa)`) as Promise<T>;

const reason = cannotRun();
const SHIWA = existsSync(`${REPO}.venv/bin/shiwa`) ? `${REPO}.venv/bin/shiwa` : "shiwa";
process.env["SHIWA_SECRET"] ??= "browser-test-secret-0123456789";

describe.skipIf(reason !== null)("the live link in chromium", () => {
  const h = new Harness();
  let room: { room: string; sender_token: string; viewer_token: string; sender_url: string };
  let sender: ChildProcess | null = null;
  let page: Page;
  let neutral: Image;

  beforeAll(async () => {
    await h.start();
    room = JSON.parse(execFileSync(SHIWA, ["room", "create", "--json", "--url", h.url], { cwd: REPO, env: process.env }).toString());
    ({ page } = await h.open(`panel=0&overlay=0&room=${room.room}&token=${room.viewer_token}`));
    await page.waitForFunction(() => (window as unknown as { shiwa: LiveHookView }).shiwa.live?.state() === "waiting", null, { timeout: 30_000 });
    neutral = await snapshot(page);
  });
  afterAll(async () => {
    sender?.kill("SIGKILL");
    await h.stop();
  });

  it("plays a room: AU1 + AU2 from a sender raise the forehead and leave the chin", async () => {
    const dir = mkdtempSync(join(tmpdir(), "shiwa-live-"));
    const csv = join(dir, "brows.csv");
    const rows = ["time,AU1,AU2"];
    for (let i = 0; i <= 60; i++) rows.push(`${(i / 30).toFixed(4)},1,1`);
    writeFileSync(csv, rows.join("\n") + "\n");
    sender = spawn(SHIWA, ["send", csv, "--loop", "--url", room.sender_url, "--token", room.sender_token], { cwd: REPO, env: process.env, stdio: "ignore" });
    await page.waitForFunction(() => (window as unknown as { shiwa: LiveHookView }).shiwa.live?.state() === "live", null, { timeout: 30_000 });
    await page.waitForFunction(() => ((window as unknown as { shiwa: LiveHookView }).shiwa.live?.stats()["frames"] ?? 0) > 30, null, { timeout: 30_000 });
    await page.waitForTimeout(1500); // the One-Euro filter settles on the held values
    await settle(page, 3);
    const raised = await snapshot(page);
    const out = process.env["SHIWA_LIVE_PNG"]; // a folder to keep the pictures in, to look at
    if (out !== undefined) {
      writeFileSync(join(out, "live-neutral.png"), encodePng(neutral));
      writeFileSync(join(out, "live-raised.png"), encodePng(raised));
    }
    const f1 = await call(page, (s) => s.project("frontalis_inner_left"));
    const f2 = await call(page, (s) => s.project("frontalis_inner_right"));
    const chin = await call(page, (s) => s.project("mentalis"));
    if (f1 === null || f2 === null || chin === null) throw new Error("expected screen positions for frontalis and mentalis");
    const diff = difference(neutral, raised);
    const top = boxStats(diff, neutral.width, { x: Math.min(f1.x, f2.x) - 20, y: f1.y - 25, w: Math.abs(f2.x - f1.x) + 40, h: 50 }, 6);
    const bottom = boxStats(diff, neutral.width, { x: chin.x - 25, y: chin.y - 15, w: 50, h: 30 }, 6);
    expect(top.changed / top.count, `forehead ${JSON.stringify(top)}`).toBeGreaterThan(0.1);
    expect(bottom.changed, `chin ${JSON.stringify(bottom)}`).toBe(0);
    const stats = await call(page, (s) => s.live?.stats() ?? {});
    expect(stats["lossPct"]).toBeLessThan(5);
    expect(stats["fps"]).toBeGreaterThan(10);
  });

  it("shows the stalled state when the sender stops", async () => {
    sender?.kill("SIGKILL");
    sender = null;
    await page.waitForFunction(() => (window as unknown as { shiwa: LiveHookView }).shiwa.live?.state() === "stalled", null, { timeout: 10_000 });
    expect(await call(page, (s) => s.live?.text() ?? "")).toContain("stream stalled");
  });

  it("a page opened with the sender token broadcasts its sliders to the room's viewers", async () => {
    const { page: own } = await h.open(`panel=0&overlay=0&room=${room.room}&token=${room.sender_token}`);
    expect(await own.evaluate(() => (window as unknown as { shiwa: { live: { role: string } } }).shiwa.live.role)).toBe("sender");
    await own.evaluate(() => {
      const s = (window as unknown as { shiwa: { setControls(v: Record<string, number>): void; live: { broadcast(on: boolean): void } } }).shiwa;
      s.setControls({ AU12: 1 });
      s.live.broadcast(true);
    });
    await own.waitForFunction(() => ((window as unknown as { shiwa: { live: { stats(): Record<string, number> } } }).shiwa.live.stats()["sent"] ?? 0) > 10, null, { timeout: 20_000 });
    await page.waitForFunction(() => (window as unknown as { shiwa: LiveHookView }).shiwa.live?.state() === "live", null, { timeout: 20_000 });
    expect(await call(page, (s) => s.live?.text() ?? "")).toMatch(/^live \d+ fps/);
    await own.evaluate(() => (window as unknown as { shiwa: { live: { broadcast(on: boolean): void } } }).shiwa.live.broadcast(false));
    await own.close();
  }, 240_000); // a second page opened while the first draws under SwiftShader: loading it can take minutes
});
