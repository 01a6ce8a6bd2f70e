/**
 * The TypeScript solver against the shared solver vectors (`shiwa testvectors` writes
 * test/fixtures/solver_vectors.json beside vectors.json, from `shiwa.track.vectors`): a reduced
 * basis, box least-squares problems, a calibrated sequence of faces with irises (478 points:
 * gaze, blinks, a turning head seen through a pinhole camera), uncalibrated faces, and the same
 * sequence solved through a turn calibration (the rest face turning, its shape bent as it turns).
 */
import { existsSync, readFileSync } from "node:fs";
import { fileURLToPath } from "node:url";
import { describe, expect, it } from "vitest";
import { BoxLeastSquares } from "../../src/BoxLeastSquares";
import { ExpressionSolver } from "../../src/ExpressionSolver";
import { SolverBasis } from "../../src/SolverBasis";

const FILE = fileURLToPath(new URL("../fixtures/solver_vectors.json", import.meta.url));
interface Expected { controls: Record<string, number>; head: number[]; confidence: number; residual: number }
interface Frame { points: number[]; image_size: [number, number]; expected: Expected }
interface Vectors {
  format: string;
  basis: unknown;
  options: { smoothness: number; sparsity: number; fov_y: number; relinearise: boolean };
  box_least_squares: Array<{ k: number; h: number[]; g: number[]; x0: number[]; x: number[] }>;
  calibration: Array<{ points: number[]; image_size: [number, number] }>;
  sequence: Frame[];
  uncalibrated: Frame[];
  turning: Array<{ points: number[]; image_size: [number, number] }>;
  turns: { rms: [number, number]; low: number[]; high: number[] };
  turned_sequence: Frame[];
}

const reason = existsSync(FILE) ? null : `no ${FILE}: run \`make testvectors\` (shiwa testvectors) first`;

describe.skipIf(reason !== null)("the solver's shared vectors", () => {
  const v = (reason === null ? JSON.parse(readFileSync(FILE, "utf8")) : null) as Vectors;
  const make = () => new ExpressionSolver(SolverBasis.fromJson(v.basis), { smoothness: v.options.smoothness, sparsity: v.options.sparsity, fovY: v.options.fov_y });

  function check(solver: ExpressionSolver, f: Frame, where: string): void {
    const got = solver.solve(Float64Array.from(f.points), f.image_size[0], f.image_size[1]);
    for (const [name, want] of Object.entries(f.expected.controls)) {
      const value = got.controls[name] ?? 0; // names outside the basis are 0 in Python's answer
      expect(Math.abs(value - want), `${where}: ${name} ${value} vs ${want}`).toBeLessThan(1e-6);
    }
    for (let a = 0; a < 3; a++) expect(Math.abs((got.head[a] as number) - (f.expected.head[a] as number)), `${where}: head[${a}]`).toBeLessThan(1e-6);
    expect(Math.abs(got.confidence - f.expected.confidence), `${where}: confidence`).toBeLessThan(1e-6);
    expect(Math.abs(got.residual - f.expected.residual), `${where}: residual`).toBeLessThan(1e-6 * Math.max(1, f.expected.residual));
  }

  it("is the format this port reads", () => {
    expect(v.format).toBe("shiwa-solver-vectors");
    expect(v.options.relinearise).toBe(true);
  });

  it("box least squares: Python's answers", () => {
    for (const b of v.box_least_squares) {
      const x = new BoxLeastSquares(b.k).solve(Float64Array.from(b.h), Float64Array.from(b.g), Float64Array.from(b.x0), new Float64Array(b.k));
      b.x.forEach((want, i) => expect(Math.abs((x[i] as number) - want), `k=${b.k} x[${i}]`).toBeLessThan(1e-9));
    }
  });

  it("a calibrated sequence (gaze, blink, a turning head): Python's reading frame after frame", () => {
    const solver = make();
    const size = v.calibration[0]?.image_size ?? [640, 480];
    solver.calibrate(v.calibration.map((c) => Float64Array.from(c.points)), size[0], size[1]);
    v.sequence.forEach((f, i) => check(solver, f, `frame ${i}`));
  });

  it("a turn calibration: Python's fit, then Python's reading of the sequence through it", () => {
    const solver = make();
    const size = v.calibration[0]?.image_size ?? [640, 480];
    solver.calibrate(v.calibration.map((c) => Float64Array.from(c.points)), size[0], size[1]);
    const t = solver.calibrateTurns(v.turning.map((c) => Float64Array.from(c.points)), size[0], size[1]);
    expect(t.frames).toBe(v.turning.length);
    for (let a = 0; a < 2; a++) expect(Math.abs((t.rms[a] as number) - (v.turns.rms[a] as number))).toBeLessThan(1e-9);
    for (let a = 0; a < 3; a++) {
      expect(Math.abs((t.low[a] as number) - (v.turns.low[a] as number))).toBeLessThan(1e-9);
      expect(Math.abs((t.high[a] as number) - (v.turns.high[a] as number))).toBeLessThan(1e-9);
    }
    v.turned_sequence.forEach((f, i) => check(solver, f, `turned frame ${i}`));
    // too little turn is refused, saying how far the head turned
    const still = Array.from({ length: 12 }, () => Float64Array.from(v.calibration[0]?.points ?? []));
    expect(() => solver.calibrateTurns(still, size[0], size[1])).toThrow(/turning 6 degrees or more.*spanning 0\.\d degrees of yaw/);
    expect(solver.turns).toBeNull();
    // a new rest shape drops the correction
    solver.calibrateTurns(v.turning.map((c) => Float64Array.from(c.points)), size[0], size[1]);
    solver.calibrate(v.calibration.map((c) => Float64Array.from(c.points)), size[0], size[1]);
    expect(solver.turns).toBeNull();
  });

  it("uncalibrated faces, each by a fresh solver", () => {
    v.uncalibrated.forEach((f, i) => check(make(), f, `uncalibrated ${i}`));
  });
});
