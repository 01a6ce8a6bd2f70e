import { describe, expect, it } from "vitest";
import { CaptureFormatError, CapturePerformance } from "../../src/CapturePerformance";
import { loadVectors } from "./vectors";

const vectors = loadVectors();
const known = vectors.controls === undefined ? undefined : (n: string) => n in (vectors.controls?.map ?? {});

describe("CapturePerformance against shiwa.anim.capture.load_capture", () => {
  it.skipIf(vectors.capture === undefined)("Live Link Face: frame times, fps, controls, head, gaze", () => {
    const c = vectors.capture;
    if (c === undefined) return;
    const cap = CapturePerformance.fromCsv(c.csv, { knownControls: known });
    expect(cap.source).toBe("livelinkface");
    expect(cap.fps).toBe(c.fps);
    expect(cap.times.length).toBe(c.times.length);
    c.times.forEach((t, i) => expect(cap.times[i] as number).toBeCloseTo(t, 9));
    const frame = cap.createFrame();
    let nonzero = 0;
    for (const s of c.samples) {
      cap.sampleInto(s.time, frame);
      cap.controlNames.forEach((n, k) => expect(frame.controls[k] as number, `t=${s.time} ${n}`).toBeCloseTo(s.controls[n] ?? 0, 9));
      for (const n of Object.keys(s.controls)) {
        expect(cap.controlNames, n).toContain(n);
        nonzero++;
      }
      s.head?.forEach((h, k) => expect(frame.head?.[k] as number, `t=${s.time} head`).toBeCloseTo(h, 9));
    }
    expect(nonzero).toBeGreaterThan(100);
  });
});

describe("CapturePerformance.fromJson against load_capture (plain JSON)", () => {
  it.skipIf(vectors.captureJson === undefined)("times, fps, controls and head at every sample", () => {
    const c = vectors.captureJson;
    if (c === undefined) return;
    const cap = CapturePerformance.fromJson(c.data, { knownControls: known });
    expect(cap.source).toBe("json");
    expect(cap.fps).toBe(c.fps);
    c.times.forEach((t, i) => expect(cap.times[i] as number).toBeCloseTo(t, 12));
    const frame = cap.createFrame();
    for (const s of c.samples) {
      cap.sampleInto(s.time, frame);
      cap.controlNames.forEach((n, k) => expect(frame.controls[k] as number, `t=${s.time} ${n}`).toBeCloseTo(s.controls[n] ?? 0, 12));
      // Python's None (no head anywhere near) is the viewer's straight-ahead head
      const want = s.head ?? [0, 0, 0];
      want.forEach((h, k) => expect(frame.head?.[k] as number, `t=${s.time} head`).toBeCloseTo(h, 12));
    }
  });
  const bad: Array<[unknown, RegExp]> = [
    [[], /non-empty list of frames/],
    [{ frames: "x" }, /'frames': a list/],
    [{ fps: -2, frames: [{}] }, /fps: expected a positive frame rate/],
    [[{ AU1: 0.5 }], /frames\[0\]: no 'time'/],
    [{ fps: 30, frames: [{ AU1: "high" }] }, /frames\[0\]: AU1: expected a number/],
    [{ fps: 30, frames: [{ AU1: 3 }] }, /AU1: expected a value in \[0, 1\]/],
    [{ fps: 30, frames: [{ controls: { AU1: 0.1 }, extra: 1 }] }, /expected keys time, head, controls/],
    [{ fps: 30, frames: [{ AU1: 0.1, head: [1, 2] }] }, /head: expected \[yaw, pitch, roll\]/],
    [[{ time: 1, AU1: 0 }, { time: 0.5, AU1: 0 }], /frames\[1\]: time 0.5 s is not after/],
  ];
  bad.forEach(([data, message], i) => {
    it(`rejects case ${i}: ${message.source}`, () => {
      expect(() => CapturePerformance.fromJson(data)).toThrow(CaptureFormatError);
      expect(() => CapturePerformance.fromJson(data)).toThrow(message);
    });
  });
});

describe("CapturePerformance reads plain CSVs and rejects bad files", () => {
  it("plain CSV with a time column", () => {
    const cap = CapturePerformance.fromCsv("time,AU1,jawOpen\n0,0,0\n0.5,1,0.5\n1.0,0,1\n");
    const f = cap.createFrame();
    expect(cap.controlNames).toEqual(["AU1", "jawOpen"]);
    cap.sampleInto(0.25, f);
    expect(f.controls[0]).toBeCloseTo(0.5, 12);
    expect(f.controls[1]).toBeCloseTo(0.25, 12);
    cap.sampleInto(5, f);
    expect(f.controls[1]).toBe(1);
    expect(cap.duration).toBe(1);
  });
  const bad: Array<[string, RegExp]> = [
    ["", /empty file/],
    ["a,b\n1,2\n", /'Timecode'.*or 'time' column/],
    ["time,AU1\n0,0\n0,0.5\n", /line 3: time 0 s is not after/],
    ["time,AU1\n0,1.5\n", /line 2: AU1: expected a value in \[0, 1\]/],
    ["time,AU1\n0,abc\n", /line 2: AU1: expected a finite number/],
    ["time,AU1\n0\n", /line 2: expected 2 cells, got 1/],
    ["time,AU1,AU1\n0,0,0\n", /duplicate columns/],
    ["Timecode,BlendShapeCount,JawOpen\n12:00:00\n", /expected 3 cells/],
    ["Timecode,BlendShapeCount,JawOpen\n12:00:00,61,0.5\n", /Timecode: expected HH:MM:SS:FF.fff/],
    ["Timecode,BlendShapeCount,HeadYaw,HeadPitch,HeadRoll\n12:00:00:01.0,61,4,0,0\n", /HeadYaw: 4 is not a head or eye angle/],
    ["time,AU1\n", /no frames/],
  ];
  bad.forEach(([text, message], i) => {
    it(`case ${i}: ${message.source}`, () => {
      expect(() => CapturePerformance.fromCsv(text)).toThrow(CaptureFormatError);
      expect(() => CapturePerformance.fromCsv(text)).toThrow(message);
    });
  });
  it("reports the columns the rig does not know", () => {
    const cap = CapturePerformance.fromCsv("time,AU1,tongueOut\n0,0.5,1\n", { knownControls: (n) => n === "AU1" });
    expect(cap.unknownNames).toEqual(["tongueOut"]);
    expect(cap.controlNames).toEqual(["AU1"]);
  });
});
