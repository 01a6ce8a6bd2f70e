"""Expression detection: speed of track + solve at 640 x 480, and the solver's accuracy.

Speed: frames of a rendered performance (the built-in head, 640 x 480) are tracked by
``FaceTracker`` (video mode, irises on) and solved by ``ExpressionSolver``; the figures are
frames per second of track + solve, and the solver's own milliseconds per frame, against the
targets (>= 30 fps, solver <= 2 ms; the solver's figure is the median of ``PASSES`` timed passes
over the frames, this machine being shared and noisy). As this suite asks, the speed is also given as a ratio to
a baseline run in the same process: one 1404 x 43 float64 matrix-vector product repeated 1000
times (the size of the solver's data term), so a slower machine shows as a slower baseline.

Accuracy (``shiwa.track.accuracy``): random smooth known performances rendered on the built-in
head and the canonical face (a random key light each, the head turning up to ~12 degrees),
tracked, solved, compared per control (mean absolute error, correlation) and for the head
pose (mean and largest angle error), with each control's signal-to-noise ratio (the controls
under ``VISIBLE_SNR`` count as not visible). The faces are painted with brows, lips and lash
lines (``rig.paint``), as the solver's observed basis is. Each moving-head sequence is solved
twice: with the turn calibration (``ExpressionSolver.calibrate_turns`` on ``TURN_SECONDS`` of
the same face at rest, turning, in the same light) and without. ``quick`` renders 4 s per face; the full run moves
every control three times (``repeats=3``, about four at a time: 42 s after the rest second)
at 10 frames a second (rendering on the CPU is nearly all its time, 0.4-2 s a frame with
llvmpipe on a shared two-core machine; the solver's smoothness prior is the only part that
sees the frame rate), and a third sequence on the canonical face with the head held still
(28 s, every control twice), which shows what the head's turn costs. Targets: MAE <= 0.1 and r >= 0.9 for the controls the landmarks see,
head within 3 degrees.
"""

from __future__ import annotations

import time

import numpy as np

FPS = 30.0
ACCURACY_FPS = 10.0
TURN_SECONDS = 20.0
"""The turn calibration's length: the resting face turning (``turn_sequence``) after its second
at rest, rendered and tracked in the sequence's light."""
PASSES = 7
"""Timed passes of the solver over the speed sequence (and of the baseline); medians reported."""
TARGET_FPS, TARGET_SOLVER_MS, TARGET_MAE, TARGET_CORR, TARGET_HEAD_DEG = 30.0, 2.0, 0.1, 0.9, 3.0


def _baseline_ms() -> float:
    rng = np.random.default_rng(0)
    a = rng.normal(size=(43, 1404))
    x = rng.normal(size=1404)
    t = time.perf_counter()
    for _ in range(1000):
        a @ x
    return (time.perf_counter() - t)


def _timed_passes(solver, found) -> list[float]:
    """Seconds of each of ``PASSES`` passes of ``solver`` over the tracked frames ``found``,
    each from a reset: the median pass is the figure (this machine is shared and noisy: a mean
    over passes takes in whatever else ran meanwhile)."""
    out = []
    for _ in range(PASSES):
        solver.reset()
        t = time.perf_counter()
        for m in found:
            solver.solve(m)
        out.append(time.perf_counter() - t)
    return out


def speed(n_frames: int = 60) -> dict:
    from shiwa.frame import Frame
    from shiwa.render.cli import load_rig, render_frames
    from shiwa.track.accuracy import random_sequence
    from shiwa.track.solver import ExpressionSolver
    from shiwa.track.tracker import FaceTracker

    rig = load_rig()
    controls, heads, names = random_sequence(n_frames, fps=FPS, rest_seconds=0.0, seed=11)
    frames = [Frame(dict(zip(names, c.tolist())), head=tuple(h)) for c, h in zip(controls, heads)]
    images = list(render_frames(rig, frames, size=(640, 480), samples=1, paint=True))
    solver = ExpressionSolver()
    with FaceTracker(video=True) as tracker:
        tracker.track(images[0])  # the first call loads the models
        marks = []
        t = time.perf_counter()
        for im in images:
            marks.append(tracker.track(im))
        t_track = time.perf_counter() - t
    found = [m for m in marks if m is not None]
    for m in found[:5]:
        solver.solve(m)
    passes = _timed_passes(solver, found)
    t_solve = float(np.median(passes))
    # the same with a turn calibration (a random one over 478 points: for the timing only)
    from shiwa.track.turns import TurnCorrection

    rng = np.random.default_rng(12)
    turned = ExpressionSolver()
    angles = rng.uniform(-0.3, 0.3, (40, 3))
    turned.turns = TurnCorrection.fit(angles, rng.normal(0.0, 1e-4, (40, 478, 3)))
    t_turned = float(np.median(_timed_passes(turned, found)))
    per_frame = (t_track + t_solve) / len(images)
    base = float(np.median([_baseline_ms() for _ in range(PASSES)]))
    out = {
        "frames": len(images), "found": len(found),
        "track_ms": 1e3 * t_track / len(images),
        "solver_ms": 1e3 * t_solve / max(1, len(found)),
        "solver_ms_fastest_pass": 1e3 * min(passes) / max(1, len(found)),
        "solver_with_turns_ms": 1e3 * t_turned / max(1, len(found)),
        "fps": 1.0 / per_frame,
        "baseline_matvec_1000_ms": 1e3 * base,
        "solver_vs_baseline": t_solve / max(1, len(found)) / base,
        "targets": {"fps": f">= {TARGET_FPS}", "solver_ms": f"<= {TARGET_SOLVER_MS}"},
    }
    print(f"track {out['track_ms']:.1f} ms/frame, solve {out['solver_ms']:.2f} ms/frame (median of {PASSES} passes, "
          f"fastest {out['solver_ms_fastest_pass']:.2f}; {out['solver_with_turns_ms']:.2f} with a turn calibration) -> {out['fps']:.1f} fps "
          f"(target >= {TARGET_FPS:.0f}); solver = {out['solver_vs_baseline']:.2f} x the baseline "
          f"({out['baseline_matvec_1000_ms']:.2f} ms for 1000 matvecs)", flush=True)
    return out


def accuracy(seconds: float, *, quick: bool = False) -> dict:
    from shiwa.render.cli import load_rig
    from shiwa.track.accuracy import (format_table, measure, random_lighting, random_sequence, solve_sequence,
                                      track_sequence, turn_sequence)
    from shiwa.track.basis import canonical_face_paths

    faces = {"builtin": load_rig, "canonical": lambda: load_rig(*canonical_face_paths())}
    seeds = {"builtin": 301, "canonical": 300}
    turn_seconds = 8.0 if quick else TURN_SECONDS
    reports = {}
    for label, make in faces.items():
        n = int(round((seconds + 1.0) * ACCURACY_FPS))
        seed = seeds[label]
        if quick:
            controls, heads, names = random_sequence(n, fps=ACCURACY_FPS, seed=seed)
        else:  # every control three times, about four at a time
            controls, heads, names = random_sequence(n, fps=ACCURACY_FPS, seed=seed, repeats=3, active=4.0)
        rig, light = make(), random_lighting(seed + 100)
        marks = track_sequence(rig, controls, heads, names, lighting=light)
        # the same face at rest, turning, in the same light: the solver's turn calibration
        tc, th, tn = turn_sequence(int(round((turn_seconds + 1.0) * ACCURACY_FPS)), fps=ACCURACY_FPS, names=names,
                                   seed=seed + 7)
        turning = track_sequence(rig, tc, th, tn, lighting=light)
        eyes = "eyeball_left" in rig.parts
        reports[label] = solve_sequence(marks, controls, heads, names, fps=ACCURACY_FPS, gaze_visible=eyes,
                                        turning=turning)
        reports[f"{label}, no turn calibration"] = solve_sequence(marks, controls, heads, names, fps=ACCURACY_FPS,
                                                                  gaze_visible=eyes)
    if not quick:  # the head held still: what the head's turn costs (every control twice, 28 s)
        n = int(round(29.0 * ACCURACY_FPS))
        controls, heads, names = random_sequence(n, fps=ACCURACY_FPS, seed=302, repeats=2, active=4.0,
                                                 head_amplitude=0.0)
        reports["canonical, head still"] = measure(faces["canonical"](), controls, heads, names, fps=ACCURACY_FPS,
                                                   lighting=random_lighting(402))
    table = format_table(reports)
    print(table, flush=True)
    out = {label: r.as_dict() for label, r in reports.items()}
    for label, r in reports.items():
        seen = r.moved & r.visible
        ok = [n for n, m, c, s in zip(r.names, r.mae, r.corr, seen)
              if s and m <= TARGET_MAE and np.isfinite(c) and c >= TARGET_CORR]
        out[label]["meets_targets"] = ok
        out[label]["not_visible"] = [n for n, v in zip(r.names, r.visible) if not v]
        out[label]["head_within_target"] = bool(r.head_max.max() <= TARGET_HEAD_DEG)
        print(f"{label}: {len(ok)} of {int(seen.sum())} visible moved controls meet MAE <= {TARGET_MAE} and r >= "
              f"{TARGET_CORR} ({int((r.moved & ~r.visible).sum())} moved but not visible); head max error "
              f"{r.head_max.max():.2f} deg (target {TARGET_HEAD_DEG})", flush=True)
    out["table"] = table
    return out


def main(quick: bool = False) -> dict:
    return {"speed": speed(30 if quick else 60), "accuracy": accuracy(4.0 if quick else 42.0, quick=quick)}


if __name__ == "__main__":
    import sys

    main(quick="--quick" in sys.argv)
