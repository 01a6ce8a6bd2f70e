/**
 * The TypeScript solver against Python's (`shiwa.track.solver.ExpressionSolver`) on the same
 * points: solver_case.py prints the served basis, synthetic tracked faces and Python's answer
 * for each (a sequence, so the smoothness prior and the warm start carry over as in a video),
 * and a calibrated case.
 */
import { execFile } from "node:child_process";
import { existsSync } from "node:fs";
import { fileURLToPath } from "node:url";
import { promisify } from "node:util";
import { beforeAll, describe, expect, it } from "vitest";
import { BoxLeastSquares } from "../../src/BoxLeastSquares";
import { ExpressionSolver } from "../../src/ExpressionSolver";
import { SimilarityFit } from "../../src/SimilarityFit";
import { SolverBasis, SolverBasisError } from "../../src/SolverBasis";

const REPO = fileURLToPath(new URL("../../../", import.meta.url));
const PYTHON = `${REPO}.venv/bin/python`;

interface Reading { controls: Record<string, number>; head: number[]; confidence: number; residual: number }
interface Case {
  basis: Record<string, unknown>;
  frames: Array<Reading & { points: number[] }>;
  calibration: Reading & { rest: number[][]; points: number[] };
}

const reason = existsSync(PYTHON) ? null : `no Python environment at ${PYTHON} (run: python3 -m uv sync --frozen --all-extras)`;

function expectReading(got: ReturnType<ExpressionSolver["solve"]>, want: Reading, where: string): void {
  for (const [name, v] of Object.entries(want.controls)) {
    if (!(name in got.controls)) {
      expect(v, `${where}: ${name} is not solved in the browser, so Python's must be 0`).toBe(0);
      continue;
    }
    expect(Math.abs((got.controls[name] as number) - v), `${where}: ${name} ${got.controls[name]} vs Python ${v}`).toBeLessThan(1e-6);
  }
  // the served basis is rounded to 9 decimals (SolverBasis.to_dict), Python solved with its own
  for (let a = 0; a < 3; a++) expect(Math.abs((got.head[a] as number) - (want.head[a] as number)), `${where}: head[${a}]`).toBeLessThan(1e-7);
  expect(Math.abs(got.confidence - want.confidence), `${where}: confidence`).toBeLessThan(1e-6);
  expect(Math.abs(got.residual - want.residual) / want.residual, `${where}: residual`).toBeLessThan(1e-5);
}

describe.skipIf(reason !== null)("the expression solver against Python's", () => {
  let data: Case;
  let basis: SolverBasis;

  beforeAll(async () => {
    const { stdout } = await promisify(execFile)(PYTHON, [`${REPO}web/test/unit/solver_case.py`], { cwd: REPO, maxBuffer: 256 << 20 });
    data = JSON.parse(stdout) as Case;
    basis = SolverBasis.fromJson(data.basis);
  }, 300_000);

  it("reads the basis Python serves", () => {
    expect(basis.controls).toContain("jawOpen");
    expect(basis.neutral.length).toBe(468 * 3);
    expect(basis.displacements.length).toBe(basis.controls.length * 468 * 3);
    expect(() => SolverBasis.fromJson({ ...data.basis, version: 99 })).toThrow(/version 1, got 99/);
    expect(() => SolverBasis.fromJson({ ...data.basis, neutral: [1, 2] })).toThrow(/neutral: expected 1404 numbers, got 2/);
    expect(() => SolverBasis.fromJson([])).toThrow(SolverBasisError);
  });

  it("gives Python's controls, head pose, confidence and residual, frame after frame", () => {
    const solver = new ExpressionSolver(basis);
    data.frames.forEach((f, i) => expectReading(solver.solve(Float64Array.from(f.points)), f, `frame ${i}`));
    // the jaw frame's reading is the point of the page: it must rise
    const jaw = data.frames.map((f) => f.controls["jawOpen"] as number);
    expect(jaw[1]).toBeGreaterThan(jaw[0] as number + 0.3);
  });

  it("calibrates on a person's resting face as Python does", () => {
    const solver = new ExpressionSolver(basis);
    solver.calibrate(data.calibration.rest.map((p) => Float64Array.from(p)), 640, 480);
    expectReading(solver.solve(Float64Array.from(data.calibration.points)), data.calibration, "calibrated");
    expect(() => solver.calibrate([], 640, 480)).toThrow(/at least one sample/);
  });

  it("reads into the caller's buffers; after reset a frame reads as a first frame", () => {
    const solver = new ExpressionSolver(basis);
    const out = { controls: new Float64Array(solver.names.length), head: new Float64Array(3), confidence: 0, residual: 0 };
    const pts = Float64Array.from((data.frames[1] as { points: number[] }).points);
    solver.solveInto(pts, 640, 480, out);
    const first = Array.from(out.controls);
    solver.reset();
    solver.solveInto(pts, 640, 480, out);
    expect(Array.from(out.controls)).toEqual(first); // reset: the same as the first frame
    expect(() => solver.solveInto(new Float64Array(10), 640, 480, out)).toThrow(/expected 1404 or 1434 numbers \(468 or 478 points\), got 10/);
  });
});

describe("the solver's parts", () => {
  it("box least squares: the unconstrained optimum inside the box, the clipped one outside", () => {
    const h = Float64Array.from([2, 0.5, 0.5, 1]);
    const box = new BoxLeastSquares(2);
    const x = new Float64Array(2);
    // inside: h x = g at x = (0.25, 0.5)
    box.solve(h, Float64Array.from([2 * 0.25 + 0.5 * 0.5, 0.5 * 0.25 + 0.5]), null, x);
    expect(x[0]).toBeCloseTo(0.25, 12);
    expect(x[1]).toBeCloseTo(0.5, 12);
    // g pulls x1 below 0 and x0 past 1: both on their bounds, and the KKT conditions hold
    const g = Float64Array.from([5, -3]);
    box.solve(h, g, null, x);
    expect(Array.from(x)).toEqual([1, 0]);
    const grad = [2 * 1 + 0.5 * 0 - 5, 0.5 * 1 + 0 + 3];
    expect(grad[0]).toBeLessThanOrEqual(0); // at 1: the gradient points out of the box
    expect(grad[1]).toBeGreaterThanOrEqual(0); // at 0: likewise
  });

  it("similarity fit: recovers a known turn, scale and shift, and reads its head angles", () => {
    const n = 50;
    const rig = new Float64Array(3 * n);
    for (let i = 0; i < 3 * n; i++) rig[i] = Math.sin(12.9898 * i) * 0.1;
    const [yaw, pitch, roll] = [0.3, -0.2, 0.1];
    // R = Ry(yaw) Rx(pitch) Rz(roll)
    const ry = [Math.cos(yaw), 0, Math.sin(yaw), 0, 1, 0, -Math.sin(yaw), 0, Math.cos(yaw)];
    const rx = [1, 0, 0, 0, Math.cos(pitch), -Math.sin(pitch), 0, Math.sin(pitch), Math.cos(pitch)];
    const rz = [Math.cos(roll), -Math.sin(roll), 0, Math.sin(roll), Math.cos(roll), 0, 0, 0, 1];
    const mul = (a: number[], b: number[]) => [0, 1, 2].flatMap((i) => [0, 1, 2].map((j) => [0, 1, 2].reduce((s, k) => s + (a[3 * i + k] as number) * (b[3 * k + j] as number), 0)));
    const r = mul(mul(ry, rx), rz);
    const cam = new Float64Array(3 * n);
    for (let i = 0; i < n; i++) {
      for (let a = 0; a < 3; a++) {
        let s = 0;
        for (let b = 0; b < 3; b++) s += (r[3 * a + b] as number) * (rig[3 * i + b] as number);
        cam[3 * i + a] = 2500 * s + [320, 240, 5][a]!;
      }
    }
    const fit = new SimilarityFit(n).fit(rig, cam, new Float64Array(n).fill(1));
    expect(fit.scale).toBeCloseTo(2500, 6);
    expect(fit.translation[0]).toBeCloseTo(320, 6);
    const angles = fit.headAngles(new Float64Array(3));
    expect(angles[0]).toBeCloseTo(yaw, 9);
    expect(angles[1]).toBeCloseTo(pitch, 9);
    expect(angles[2]).toBeCloseTo(roll, 9);
    expect(fit.inlierFraction).toBeCloseTo(1, 6);
    expect(() => new SimilarityFit(n).fit(rig, cam, new Float64Array(n))).toThrow(/positive sum/);
  });
});
