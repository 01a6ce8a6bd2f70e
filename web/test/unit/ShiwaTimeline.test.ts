import { describe, expect, it } from "vitest";
import { ShiwaTimeline, TimelineFormatError } from "../../src/ShiwaTimeline";
import { loadVectors } from "./vectors";

const vectors = loadVectors();

function close(a: number | Record<string, number> | null, b: number | Record<string, number> | null, where: string): void {
  if (b === null || typeof b === "number") {
    if (b === null) expect(a, where).toBeNull();
    else expect(a as number, where).toBeCloseTo(b, 12);
    return;
  }
  expect(typeof a, where).toBe("object");
  const ra = a as Record<string, number>;
  expect(Object.keys(ra).sort(), where).toEqual(Object.keys(b).sort());
  for (const k of Object.keys(b)) expect(ra[k] as number, `${where}.${k}`).toBeCloseTo(b[k] as number, 12);
}

describe("ShiwaTimeline against shiwa.anim.timeline.Timeline.at", () => {
  for (const which of ["demo", "mixed"] as const) {
    it.skipIf(vectors.timeline === undefined)(`${which}: every sample`, () => {
      const tv = vectors.timeline?.[which];
      if (tv === undefined) throw new Error(`no ${which} timeline in the vectors`);
      const tl = new ShiwaTimeline(tv.timeline);
      const frame = tl.createFrame();
      expect(tv.samples.length).toBeGreaterThan(50);
      for (const s of tv.samples) {
        tl.sampleInto(s.time, frame);
        const where = `${which} t=${s.time}`;
        tl.controlNames.forEach((n, k) => expect(frame.controls[k] as number, `${where} ${n}`).toBeCloseTo(s.controls[n] ?? 0, 12));
        close(frame.nS, s.n_s, `${where} n_s`);
        close(frame.nT, s.n_t, `${where} n_t`);
        if (s.head === null) expect(frame.head, where).toBeNull();
        else s.head.forEach((h, c) => expect(frame.head?.[c] as number, `${where} head`).toBeCloseTo(h, 12));
      }
    });
  }
});

describe("ShiwaTimeline rejects malformed files with the key named", () => {
  const bad: Array<[unknown, RegExp]> = [
    [[], /expected an object/],
    [{ keyframes: [] }, /non-empty/],
    [{ keyframes: [{ time: 1 }, { time: 0.5 }] }, /keyframes\[1\]\.time: expected times increasing/],
    [{ keyframes: [{ time: 0, controls: { AU1: 2 } }] }, /controls\.AU1: expected a number in \[0, 1\]/],
    [{ keyframes: [{ time: 0, n_s: -3 }] }, /n_s: expected a number in \[-1/],
    [{ keyframes: [{ time: 0, transition: { kind: "jump" } }] }, /transition\.kind/],
    [{ keyframes: [{ time: 0, colour: 1 }] }, /unknown key 'colour'/],
    [{ format: "other", keyframes: [{ time: 0 }] }, /format/],
    [{ keyframes: [{ time: 0, head: [1, 2] }] }, /head/],
  ];
  bad.forEach(([data, message], i) => {
    it(`case ${i}`, () => {
      expect(() => new ShiwaTimeline(data)).toThrow(TimelineFormatError);
      expect(() => new ShiwaTimeline(data)).toThrow(message);
    });
  });
  it("reports control names the rig does not know", () => {
    const tl = new ShiwaTimeline({ keyframes: [{ time: 0, controls: { AU1: 1, mystery: 0.5 } }] }, { knownControls: (n) => n === "AU1" });
    expect(tl.unknownNames).toEqual(["mystery"]);
  });
});
