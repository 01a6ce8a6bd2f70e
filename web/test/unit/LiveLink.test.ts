/** The receiver's parts: the jitter buffer, the One-Euro filter, the live link's stalled state. */
import { afterEach, describe, expect, it, vi } from "vitest";
import { JitterBuffer } from "../../src/JitterBuffer";
import { LiveLink } from "../../src/LiveLink";
import { OneEuro } from "../../src/OneEuro";
import { encodeFrame, encodeSchema } from "../../src/Protocol";
import { loadVectors } from "./vectors";

describe("JitterBuffer", () => {
  it("plays the sender's frames a delay behind, interpolated, and adapts the delay to the jitter", () => {
    const jb = new JitterBuffer(1);
    const v = new Float64Array(1);
    const head = new Float64Array(3);
    const gaze = new Float64Array(4);
    // frames every 20 ms with value = t / 1000, arriving with a 5 ms transit (no jitter)
    for (let i = 0; i < 20; i++) jb.push(i + 1, 1000 + 20 * i, [i / 50], [0.01 * i, 0, 0], null, 1005 + 20 * i);
    expect(jb.offset).toBe(5);
    expect(jb.jitter).toBe(0);
    expect(jb.target).toBe(50); // min delay: the interval (20 ms) + 4 * 0 is below it
    // at local 1300 the play point is sender 1300 - 5 - 50 = 1245: between frames at 1240 and 1260
    jb.sample(1300, v, head, gaze);
    expect(v[0]).toBeCloseTo((12 + 0.25) / 50, 9);
    expect(head[0]).toBeCloseTo(0.01 * 12.25, 6); // a slerp of small yaws is their lerp
    // past the newest frame: hold it
    expect(jb.sample(2000, v, head, gaze)).toBe("holding");
    expect(v[0]).toBeCloseTo(19 / 50, 9);
    // late and duplicate frames are dropped
    expect(jb.push(5, 1080, [0], null, null, 2000)).toBe(false);
    expect(jb.late).toBe(1);
    // jittery arrivals raise the target delay, bounded by 200 ms
    const noisy = new JitterBuffer(1);
    for (let i = 0; i < 200; i++) noisy.push(i + 1, 20 * i, [0], null, null, 20 * i + (i % 2 === 0 ? 0 : 60));
    expect(noisy.jitter).toBeGreaterThan(30);
    expect(noisy.target).toBe(200);
  });

  it("slerps head rotations on the short way (yaw across a large turn)", () => {
    const jb = new JitterBuffer(1);
    const v = new Float64Array(1);
    const head = new Float64Array(3);
    jb.push(1, 1000, [0], [-1.0, 0.2, 0], null, 1000);
    jb.push(2, 1100, [1], [1.0, 0.2, 0], null, 1100);
    jb.sample(1100, v, head, new Float64Array(4)); // sender time 1050: halfway
    expect(v[0]).toBeCloseTo(0.5, 9);
    expect(head[0]).toBeCloseTo(0, 6);
    expect(head[1]).toBeGreaterThan(0.2); // a great-circle midpoint lies above the pitched endpoints
  });
});

describe("OneEuro", () => {
  it("filters as shiwa.track.filter does (the shared test vectors)", () => {
    const cases = loadVectors().oneEuro?.cases ?? [];
    expect(cases.length).toBeGreaterThan(0);
    for (const c of cases) {
      const f = new OneEuro(c.channels, { minCutoff: c.minCutoff, beta: c.beta, dCutoff: c.dCutoff });
      const x = new Float64Array(c.channels);
      for (let i = 0; i < c.dt.length; i++) {
        for (let k = 0; k < c.channels; k++) x[k] = c.x[i * c.channels + k] as number;
        f.filter(x, c.dt[i] as number);
        for (let k = 0; k < c.channels; k++) expect(x[k]).toBeCloseTo(c.y[i * c.channels + k] as number, 12);
      }
    }
  });

  it("smooths a still noisy signal strongly and follows a fast one closely", () => {
    const f = new OneEuro(1, { minCutoff: 0.5, beta: 0.5 });
    const x = new Float64Array(1);
    let seed = 7;
    const noise = () => ((seed = (seed * 16807) % 2147483647) / 2147483647 - 0.5) * 0.1;
    let spread = 0;
    for (let i = 0; i < 300; i++) {
      x[0] = 0.5 + noise();
      f.filter(x, 1 / 60);
      if (i > 100) spread = Math.max(spread, Math.abs((x[0] as number) - 0.5));
    }
    expect(spread).toBeLessThan(0.02); // the raw noise reaches 0.05
    const g = new OneEuro(1, { minCutoff: 1, beta: 5 });
    let lag = 0;
    for (let i = 0; i < 60; i++) {
      x[0] = i / 60;
      g.filter(x, 1 / 60);
      if (i > 20) lag = Math.max(lag, i / 60 - (x[0] as number));
    }
    expect(lag).toBeLessThan(0.05);
  });
});

describe("LiveLink", () => {
  afterEach(() => vi.useRealTimers());

  it("plays received frames, then shows the stalled state and eases to neutral", () => {
    vi.useFakeTimers({ toFake: ["performance", "Date"] });
    const link = new LiveLink("ws://127.0.0.1:1/live/room", { knownControls: (n) => n !== "unknownName" });
    const seen: string[][] = [];
    link.onSchema = (l) => seen.push(l.controlNames);
    link.receive(encodeSchema({ stream: 3, names: ["AU1", "unknownName"], head: true, gaze: false }).buffer as ArrayBuffer, performance.now(), Date.now());
    expect(seen[0]).toEqual(["AU1", "unknownName", "eyeBlinkLeft", "eyeBlinkRight"]);
    expect(link.unknownNames).toEqual(["unknownName"]);
    const out = link.createFrame();
    for (let i = 1; i <= 60; i++) {
      const now = Date.now();
      link.receive(encodeFrame({ stream: 3, seq: i, timeUs: now * 1000, values: Float64Array.of(0.8, 0), head: [0.2, 0, 0], gaze: null }).buffer as ArrayBuffer, performance.now(), now);
      vi.advanceTimersByTime(1000 / 60);
      link.sampleInto(0, out);
    }
    expect(link.state).toBe("live");
    expect(out.controls[0]).toBeCloseTo(0.8, 3);
    expect(out.head?.[0]).toBeCloseTo(0.2, 2);
    expect(link.stats.lossPct).toBe(0);
    vi.advanceTimersByTime(700);
    link.sampleInto(0, out);
    expect(link.state).toBe("stalled");
    expect(link.describe()).toContain("stream stalled");
    expect(out.controls[0]).toBeCloseTo(0.8, 3); // held
    vi.advanceTimersByTime(3000);
    link.sampleInto(0, out);
    expect(out.controls[0]).toBeCloseTo(0, 6); // eased to neutral
    expect(out.head?.[0]).toBeCloseTo(0, 6);
  });

  it("does not call a slow stream stalled between its frames, and still stalls when it stops", () => {
    vi.useFakeTimers({ toFake: ["performance", "Date"] });
    const link = new LiveLink("ws://127.0.0.1:1/live/room");
    link.receive(encodeSchema({ stream: 5, names: ["AU1"], head: false, gaze: false }).buffer as ArrayBuffer, performance.now(), Date.now());
    const out = link.createFrame();
    const states = new Set<string>();
    // a sender tracking at 1.25 frames a second, sampled by the viewer at 20 frames a second
    for (let i = 1; i <= 12; i++) {
      const now = Date.now();
      link.receive(encodeFrame({ stream: 5, seq: i, timeUs: now * 1000, values: Float64Array.of(0.6), head: null, gaze: null }).buffer as ArrayBuffer, performance.now(), now);
      for (let k = 0; k < 16; k++) {
        vi.advanceTimersByTime(50);
        link.sampleInto(0, out);
        if (i > 3) states.add(link.state);
      }
    }
    expect(link.stallAfter).toBeGreaterThan(2000);
    expect(link.stallAfter).toBeLessThanOrEqual(link.options.stallMax);
    expect([...states]).toEqual(["live"]);
    expect(out.controls[0]).toBeCloseTo(0.6, 3);
    vi.advanceTimersByTime(link.options.stallMax + 100);
    link.sampleInto(0, out);
    expect(link.state).toBe("stalled");
  });
});
