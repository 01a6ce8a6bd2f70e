import { describe, expect, it } from "vitest";
import { EYE_SCALE, eyeSquare, toCrop, toImage } from "../../src/EyeSquare";

const INPUT = 64;

function apply(m: number[], x: number, y: number): [number, number] {
  const [a, b, c, d, e, f] = m as [number, number, number, number, number, number];
  return [a * x + c * y + e, b * x + d * y + f];
}

describe("the eye's square for the iris model", () => {
  it("puts the two corners on its middle line, 1 / 2.3 of the side apart, the first on the left", () => {
    // a tilted eye: corners 40 px apart, turned 20 degrees
    const t = (20 * Math.PI) / 180;
    const [ax, ay] = [300, 200];
    const [bx, by] = [ax + 40 * Math.cos(t), ay + 40 * Math.sin(t)];
    const sq = eyeSquare(ax, ay, bx, by, false);
    if (sq === null) throw new Error("expected a square");
    expect(sq.side).toBeCloseTo(EYE_SCALE * 40 * Math.cos(t), 9);
    const m = toCrop(sq, INPUT);
    const [u0, v0] = apply(m, ax, ay);
    const [u1, v1] = apply(m, bx, by);
    expect(v0).toBeCloseTo(INPUT / 2, 9);
    expect(v1).toBeCloseTo(INPUT / 2, 9);
    expect(u0).toBeLessThan(INPUT / 2);
    expect(u1).toBeGreaterThan(INPUT / 2);
    expect(u1 - u0).toBeCloseTo((INPUT * 40) / sq.side, 9);
    expect(u0 + u1).toBeCloseTo(INPUT, 9);
  });

  it("mirrors the other eye: its first corner lands on the right, and down stays down", () => {
    const sq = eyeSquare(400, 210, 440, 214, true);
    if (sq === null) throw new Error("expected a square");
    const m = toCrop(sq, INPUT);
    expect(apply(m, 400, 210)[0]).toBeGreaterThan(INPUT / 2);
    expect(apply(m, 440, 214)[0]).toBeLessThan(INPUT / 2);
    expect(apply(m, 420, 230)[1]).toBeGreaterThan(apply(m, 420, 200)[1]);
  });

  it("maps the model's points back where they came from, mirrored or not", () => {
    for (const mirrored of [false, true]) {
      for (const turn of [-0.4, 0, 0.3]) {
        const sq = eyeSquare(250, 180, 250 + 36 * Math.cos(turn), 180 + 36 * Math.sin(turn), mirrored);
        if (sq === null) throw new Error("expected a square");
        const m = toCrop(sq, INPUT);
        for (const [x, y] of [[260, 175], [280, 190], [251, 181], [300, 160]] as const) {
          const [u, v] = apply(m, x, y);
          const [x2, y2] = toImage(sq, INPUT, u, v);
          expect(x2).toBeCloseTo(x, 9);
          expect(y2).toBeCloseTo(y, 9);
        }
        // the square's middle is the corners' midpoint
        const [cx, cy] = toImage(sq, INPUT, INPUT / 2, INPUT / 2);
        expect(cx).toBeCloseTo(sq.cx, 9);
        expect(cy).toBeCloseTo(sq.cy, 9);
      }
    }
  });

  it("gives no square for corners under a pixel apart", () => {
    expect(eyeSquare(100, 100, 100.2, 100.1, false)).toBeNull();
  });
});
