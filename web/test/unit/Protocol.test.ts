/** The TypeScript codec against the Python one: the shared vectors, round trips, fuzzing. */
import { readFileSync } from "node:fs";
import { fileURLToPath } from "node:url";
import { describe, expect, it } from "vitest";
import { decode, encodeEnd, encodeFrame, encodeSchema, frameSize, MAX_NAMES, ProtocolError, type FrameMessage } from "../../src/Protocol";

interface OkVector {
  kind: "schema" | "frame" | "end";
  hex: string;
  stream: number;
  names?: string[];
  head?: boolean | number[] | null;
  gaze?: boolean | number[] | null;
  seq?: number;
  time_us?: number;
  quantized?: number[];
}
const vectors = JSON.parse(readFileSync(fileURLToPath(new URL("../fixtures/live-vectors.json", import.meta.url)), "utf8")) as {
  version: number;
  ok: OkVector[];
  bad: Array<{ hex: string; fault: string }>;
};
const bytes = (hex: string) => Uint8Array.from(hex.match(/../g) ?? [], (h) => parseInt(h, 16));
const hex = (b: Uint8Array) => Array.from(b, (x) => x.toString(16).padStart(2, "0")).join("");

describe("the live protocol (shared vectors with shiwa.live.protocol)", () => {
  it("decodes every valid vector as Python does, and encodes it to the same bytes", () => {
    expect(vectors.version).toBe(1);
    for (const v of vectors.ok) {
      const m = decode(bytes(v.hex));
      expect(m.kind).toBe(v.kind);
      expect(m.stream).toBe(v.stream);
      if (m.kind === "schema") {
        expect(m.names).toEqual(v.names);
        expect([m.head, m.gaze]).toEqual([v.head, v.gaze]);
        expect(hex(encodeSchema(m))).toBe(v.hex);
      } else if (m.kind === "frame") {
        expect([m.seq, m.timeUs]).toEqual([v.seq, v.time_us]);
        expect(Array.from(m.values, (x) => Math.round(x * 65535))).toEqual(v.quantized);
        if (Array.isArray(v.head)) v.head.forEach((a, i) => expect(m.head?.[i]).toBeCloseTo(a, 4));
        else expect(m.head).toBeNull();
        if (Array.isArray(v.gaze)) v.gaze.forEach((a, i) => expect(m.gaze?.[i]).toBeCloseTo(a, 4));
        else expect(m.gaze).toBeNull();
        expect(hex(encodeFrame(m))).toBe(v.hex);
      } else {
        expect(hex(encodeEnd(m.stream))).toBe(v.hex);
      }
    }
  });

  it("rejects every malformed vector with a ProtocolError naming the fault", () => {
    expect(vectors.bad.length).toBeGreaterThanOrEqual(15);
    for (const b of vectors.bad) {
      let error: unknown = null;
      try {
        decode(bytes(b.hex));
      } catch (e) {
        error = e;
      }
      expect(error, b.hex.slice(0, 40)).toBeInstanceOf(ProtocolError);
      expect((error as Error).message.toLowerCase()).toContain(b.fault.toLowerCase());
    }
  });

  it("round-trips frames within the quantization step, and sizes them under a datagram", () => {
    const values = Float64Array.from({ length: 52 }, (_, i) => i / 51);
    const m: Omit<FrameMessage, "kind"> = { stream: 9, seq: 12, timeUs: 1_765_000_000_000_123, values, head: [0.1, -0.2, 0.3], gaze: [0.05, -0.05, 0.5, -1] };
    const out = decode(encodeFrame(m));
    if (out.kind !== "frame") throw new Error("expected a frame");
    expect(out.timeUs).toBe(m.timeUs);
    out.values.forEach((x, i) => expect(Math.abs(x - (values[i] as number))).toBeLessThanOrEqual(0.5 / 65535 + 1e-12));
    expect(frameSize(MAX_NAMES, true, true)).toBeLessThan(1200);
    expect(() => encodeFrame({ ...m, values: Float64Array.of(1.5) })).toThrow(/values\[0\]: expected a value in \[0, 1\]/);
    expect(() => encodeFrame({ ...m, head: [4, 0, 0] })).toThrow(ProtocolError);
    expect(() => encodeSchema({ stream: 1, names: ["a", "a"], head: false, gaze: false })).toThrow(/duplicates/);
  });

  it("fuzzed bytes raise only ProtocolError", () => {
    let seed = 12345;
    const rand = () => ((seed = (seed * 1103515245 + 12345) >>> 0) / 2 ** 32);
    const valid = vectors.ok.map((v) => bytes(v.hex));
    for (let k = 0; k < 3000; k++) {
      let b: Uint8Array;
      if (k % 2 === 0) b = Uint8Array.from({ length: Math.floor(rand() * 300) }, () => Math.floor(rand() * 256));
      else {
        const base = valid[k % valid.length] as Uint8Array;
        b = base.slice(0, Math.max(0, base.length + Math.floor(rand() * 6) - 3));
        for (let f = 0; f < 3; f++) if (b.length > 0) b[Math.floor(rand() * b.length)] = Math.floor(rand() * 256);
      }
      try {
        const m = decode(b);
        if (m.kind === "frame") for (const x of m.values) expect(x >= 0 && x <= 1).toBe(true);
      } catch (e) {
        expect(e).toBeInstanceOf(ProtocolError);
      }
    }
  });
});
