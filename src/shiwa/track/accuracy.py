"""How well the solver reads shiwa's own faces: render known controls, track, solve, compare.

``random_sequence`` makes a smooth random performance: a second at rest (the calibration),
then raised-cosine pulses of random controls (each 0.4-2 s long, peaks 0.3-1.0, about
``active`` controls moving at any instant; left/right opposites such as jawLeft and jawRight
never overlap; mouthClose, the lips met over an open jaw, never exceeds jawOpen) and a slow
head motion (sums of low sinusoids, up to about 12 degrees of yaw).
``measure`` renders it on a rig (front camera, 640 x 480, a lighting drawn per sequence, the
face painted with brows, lips and lash lines where it has none: ``rig.paint``), tracks it with
``FaceTracker`` (video mode), calibrates the solver on the first second (and, asked, on a
``turn_sequence`` of the resting face turning: ``ExpressionSolver.calibrate_turns``) and
solves the rest; ``AccuracyReport`` holds per-control mean absolute error and correlation and
the head's angle errors (degrees) over the frames after the first second.

It also says how far each control stands out of the tracker's error on that sequence, its
signal-to-noise ratio (``AccuracyReport.snr``): with ``D_k`` the control's basis displacement,
``W`` the solve's coordinate weights and ``e`` each frame's misfit left when the true values of
every control are put through the basis (``r - B c_true``: the tracker's error, its reading of
the head's turn and the light, and the basis's own error),
``snr_k = |D_k|_W^2 / std(e . W D_k)``: a control at 1 over the spread of everything else the
points do along its own direction. A control under ``VISIBLE_SNR`` is not told apart from that
error however the solve weighs it; such controls are counted as not visible.

The figures are in docs/benchmarks.md; ``bench/bench_track.py`` runs this.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import ShiwaError
from ..runtime.controls import ARKIT_BLENDSHAPES
from .basis import GAZE_CONTROLS, UNSEEN_CONTROLS
from .tracker import N_MESH

__all__ = ["EXCLUSIVE_PAIRS", "VISIBLE_SNR", "AccuracyReport", "random_sequence", "turn_sequence", "random_lighting",
           "track_sequence",
           "solve_sequence", "measure", "format_table"]

EXCLUSIVE_PAIRS = (("jawLeft", "jawRight"), ("mouthLeft", "mouthRight"))
"""Opposite controls whose sum cancels on the face: a sequence moves one of each pair at a time."""
VISIBLE_SNR = 3.0
"""The signal-to-noise ratio (``AccuracyReport.snr``) under which a control counts as not
visible: at full weight it moves the points less than three standard deviations of the misfit."""


def random_sequence(n_frames: int, *, fps: float = 30.0, names: Sequence[str] | None = None, active: float = 3.0,
                    head_amplitude: float = 0.2, rest_seconds: float = 1.0, repeats: int | None = None,
                    seed: int = 0):
    """(controls (T, K) in [0, 1], heads (T, 3) radians, names): a smooth random performance.

    names : the controls that may move (default: ARKit-52 less ``UNSEEN_CONTROLS``)
    active : about how many controls move at any instant
    head_amplitude : the yaw's largest excursion, radians (pitch 0.6 and roll 0.4 of it)
    rest_seconds : the first frames at rest, head still (what ``calibrate`` takes)
    repeats : if given, every control gets exactly this many pulses (in a shuffled order, at
        random times) instead of ``active`` setting how many are drawn; choose the length so
        that about ``len(names) * repeats * 1.2 / active`` seconds follow the rest
    """
    if n_frames < 2 or fps <= 0:
        raise ShiwaError(f"expected at least 2 frames at a positive fps, got {n_frames} at {fps}")
    if repeats is not None and repeats < 1:
        raise ShiwaError(f"repeats: expected at least 1 pulse per control, got {repeats}")
    names = [n for n in ARKIT_BLENDSHAPES if n not in UNSEEN_CONTROLS] if names is None else list(names)
    rng = np.random.default_rng(seed)
    t = np.arange(n_frames) / fps
    start = rest_seconds
    span = max(t[-1] - start, 1e-9)
    c = np.zeros((n_frames, len(names)))
    mean_len = 1.2
    if repeats is None:
        n_pulses = max(1, int(round(active * span / mean_len)))
        order = None
    else:
        order = rng.permutation(np.repeat(np.arange(len(names)), repeats))
        n_pulses = len(order)
    busy = {n: [] for n in names}
    partner = {a: b for a, b in EXCLUSIVE_PAIRS} | {b: a for a, b in EXCLUSIVE_PAIRS}
    for p in range(n_pulses):
        for _try in range(20):
            k = int(rng.integers(len(names))) if order is None else int(order[p])
            name = names[k]
            length = float(rng.uniform(0.4, 2.0))
            t0 = float(rng.uniform(start, max(start, t[-1] - length)))
            clash = any(a < t0 + length and t0 < b for a, b in busy.get(partner.get(name, ""), []))
            if not clash:
                break
        else:
            continue
        busy[name].append((t0, t0 + length))
        peak = float(rng.uniform(0.3, 1.0))
        u = (t - t0) / length
        inside = (u > 0) & (u < 1)
        c[inside, k] += peak * 0.5 * (1 - np.cos(2 * math.pi * u[inside]))
    np.clip(c, 0.0, 1.0, out=c)
    if "mouthClose" in names and "jawOpen" in names:  # ARKit's mouthClose: lips met over an open jaw
        k, j = names.index("mouthClose"), names.index("jawOpen")
        np.minimum(c[:, k], c[:, j], out=c[:, k])
    heads = np.zeros((n_frames, 3))
    ramp = np.clip((t - start) / 1.0, 0.0, 1.0)
    for axis, amp in enumerate((head_amplitude, 0.6 * head_amplitude, 0.4 * head_amplitude)):
        for _ in range(3):
            f = float(rng.uniform(0.05, 0.35))
            ph = float(rng.uniform(0, 2 * math.pi))
            heads[:, axis] += amp / 3 * np.sin(2 * math.pi * f * (t - start) + ph) - amp / 3 * math.sin(ph)
    heads *= ramp[:, None]
    return c, heads, names


def turn_sequence(n_frames: int, *, fps: float = 30.0, names: Sequence[str] | None = None, amplitude: float = 0.3,
                  rest_seconds: float = 1.0, seed: int = 0):
    """(controls (T, K) all 0, heads (T, 3) radians, names): the resting face turning slowly
    (what ``ExpressionSolver.calibrate_turns`` takes): after ``rest_seconds`` looking ahead,
    yaw and pitch each a sum of three low sinusoids reaching about ``amplitude`` radians, the
    roll about half of it, eased in over a second."""
    if n_frames < 2 or fps <= 0:
        raise ShiwaError(f"expected at least 2 frames at a positive fps, got {n_frames} at {fps}")
    names = [n for n in ARKIT_BLENDSHAPES if n not in UNSEEN_CONTROLS] if names is None else list(names)
    rng = np.random.default_rng(seed)
    t = np.arange(n_frames) / fps
    heads = np.zeros((n_frames, 3))
    for axis, amp in enumerate((amplitude, amplitude, 0.55 * amplitude)):
        for _ in range(3):
            f = float(rng.uniform(0.07, 0.3))
            ph = float(rng.uniform(0, 2 * math.pi))
            heads[:, axis] += amp / 2 * np.sin(2 * math.pi * f * t + ph)
    heads *= np.clip(t - rest_seconds, 0.0, 1.0)[:, None]
    return np.zeros((n_frames, len(names))), heads, names


def random_lighting(seed: int):
    """A ``Lighting`` with the key light drawn around the default's place and a random
    brightness (0.7-1.3 of the default); the fill and rim as the default's."""
    from ..render.offscreen import DEFAULT_LIGHTING, Light, Lighting

    rng = np.random.default_rng(seed)
    d = np.array(DEFAULT_LIGHTING.key.direction) + rng.normal(0, 0.35, 3)
    d[2] = abs(d[2]) + 0.2  # from the camera's side
    d /= np.linalg.norm(d)
    gain = float(rng.uniform(0.7, 1.3))
    key = Light(tuple(d), tuple(gain * np.array(DEFAULT_LIGHTING.key.color)))
    return Lighting(key=key, fill=DEFAULT_LIGHTING.fill, rim=DEFAULT_LIGHTING.rim)


@dataclass(frozen=True)
class AccuracyReport:
    """Per-control errors over the frames after the rest second.

    names : the controls compared; mae : (K,) mean absolute error; corr : (K,) Pearson
    correlation of solved and true values (NaN where either is constant); moved : (K,) whether
    the control moved in the truth; head_error : (3,) mean absolute (yaw, pitch, roll) error,
    degrees; head_max : (3,) the largest, degrees; lost : frames the tracker found no face in;
    frames : frames compared; seconds : their span; snr : (K,) each control's signal-to-noise
    ratio on the sequence (see the module; NaN for the gaze, read from the irises, and for
    ``UNSEEN_CONTROLS``)
    """

    names: tuple[str, ...]
    mae: np.ndarray
    corr: np.ndarray
    moved: np.ndarray
    head_error: np.ndarray
    head_max: np.ndarray
    lost: int
    frames: int
    seconds: float
    snr: np.ndarray | None = None
    gaze_visible: bool = True

    @property
    def visible(self) -> np.ndarray:
        """(K,) bool: the controls whose ``snr`` reaches ``VISIBLE_SNR``; the gaze (read from the
        irises, no ``snr``) as ``gaze_visible`` says (False for a face whose eyes are skin)."""
        if self.snr is None:
            out = np.ones(len(self.names), dtype=bool)
        else:
            out = ~(self.snr < VISIBLE_SNR)
        gaze = np.array([n in GAZE_CONTROLS for n in self.names], dtype=bool)
        out[gaze] = self.gaze_visible
        return out

    def as_dict(self) -> dict:
        return {
            "frames": self.frames, "seconds": self.seconds, "lost": self.lost,
            "head_mae_deg": [round(float(x), 3) for x in self.head_error],
            "head_max_deg": [round(float(x), 3) for x in self.head_max],
            "controls": {n: {"mae": round(float(m), 4), "corr": None if not np.isfinite(r) else round(float(r), 4),
                             "snr": None if self.snr is None or not np.isfinite(q) else round(float(q), 3)}
                         for n, m, r, q in zip(self.names, self.mae, self.corr,
                                               self.snr if self.snr is not None else self.mae)},
        }


def _compare(names, truth, solved, heads_true, heads_solved, lost, fps, snr=None):
    mae = np.abs(solved - truth).mean(axis=0)
    corr = np.full(len(names), np.nan)
    for k in range(len(names)):
        a, b = truth[:, k], solved[:, k]
        if a.std() > 1e-9 and b.std() > 1e-9:
            corr[k] = float(np.corrcoef(a, b)[0, 1])
    herr = np.degrees(np.abs(heads_solved - heads_true))
    return AccuracyReport(tuple(names), mae, corr, truth.max(axis=0) > 0.05, herr.mean(axis=0), herr.max(axis=0),
                          lost, len(truth), len(truth) / fps, snr)


def _snr(solver, names, truth, displacements, gaze) -> np.ndarray:
    """(K,) each solved control's signal-to-noise ratio (the module) from the frames' posed
    displacements (T, 1404, face sizes), the true values (T, K) and the gaze read (T, 8)."""
    b = solver.basis
    cols = [names.index(c) if c in names else -1 for c in b.controls]
    c_true = np.stack([truth[:, i] if i >= 0 else np.zeros(len(truth)) for i in cols], axis=1)
    misfit = displacements - c_true @ solver._d0 - gaze @ solver._gaze
    out = np.full(len(names), np.nan)
    for k, c in enumerate(b.controls):
        if c in names:
            u = solver._d0[k] * solver._w
            spread = float((misfit @ u).std())
            out[names.index(c)] = float(u @ solver._d0[k]) / spread if spread > 0 else np.inf
    return out


def track_sequence(rig, controls: np.ndarray, heads: np.ndarray, names: Sequence[str], *, size=(640, 480),
                   lighting=None, progress: bool = True) -> list:
    """Render ``controls`` (T, K) and ``heads`` (T, 3) on ``rig`` and track each frame
    (``FaceTracker``, video mode): T ``FaceLandmarks`` or None (lost)."""
    from tqdm import tqdm

    from ..frame import Frame
    from ..render.cli import render_frames
    from .tracker import FaceTracker

    frames = (Frame(dict(zip(names, row.tolist())), head=tuple(h)) for row, h in zip(controls, heads))
    options = {} if lighting is None else {"light": lighting}
    images = render_frames(rig, frames, size=size, samples=1, paint=True, **options)
    with FaceTracker(video=True) as tracker:
        return [tracker.track(im) for im in tqdm(images, total=len(controls), desc="render and track",
                                                 unit="frame", disable=not progress)]


def solve_sequence(landmarks: Sequence, controls: np.ndarray, heads: np.ndarray, names: Sequence[str], *,
                   fps: float = 30.0, solver=None, rest_seconds: float = 1.0,
                   gaze_visible: bool = True, turning: Sequence | None = None) -> AccuracyReport:
    """Calibrate ``solver`` (default: a new ``ExpressionSolver``) on the tracked frames of the
    first ``rest_seconds`` (and, given ``turning``, the tracked frames of a ``turn_sequence``,
    on its turns: ``calibrate_turns``), solve the rest (a lost frame resets the solver: a gap,
    not a jump) and compare with the truth. ``gaze_visible``: whether the face has eyeballs
    the tracker's iris points can follow (``AccuracyReport.visible``)."""
    from .solver import ExpressionSolver

    solver = ExpressionSolver() if solver is None else solver
    n_rest = max(1, int(round(rest_seconds * fps)))
    rest = [lm for lm in landmarks[:n_rest] if lm is not None]
    if not rest:
        raise ShiwaError("accuracy: expected the tracker to find the rest face, got none")
    solver.calibrate(rest)
    if turning is not None:
        solver.calibrate_turns([lm for lm in turning[n_rest:] if lm is not None])
    truth, solved, h_true, h_solved, disp, gaze = [], [], [], [], [], []
    lost = 0
    for i in range(n_rest, len(landmarks)):
        lm = landmarks[i]
        if lm is None:
            lost += 1
            solver.reset()
            continue
        _, q = solver._posed(lm, solver._neutral, solver._prev_fit)  # the displacement the solve sees, for the snr
        disp.append(((q[:N_MESH] - solver._neutral) / solver.basis.face_size).ravel())
        sol = solver.solve(lm)
        gaze.append(solver._prev_gaze.copy())
        truth.append(controls[i])
        solved.append([sol.controls[n] for n in names])
        h_true.append(heads[i])
        h_solved.append(sol.head)
    if not truth:
        raise ShiwaError("accuracy: expected tracked frames after the rest second, got none")
    truth = np.array(truth)
    snr = _snr(solver, list(names), truth, np.array(disp), np.array(gaze))
    report = _compare(names, truth, np.array(solved), np.array(h_true), np.array(h_solved), lost, fps, snr)
    return dataclasses.replace(report, gaze_visible=bool(gaze_visible))


def measure(rig, controls: np.ndarray, heads: np.ndarray, names: Sequence[str], *, fps: float = 30.0,
            size=(640, 480), lighting=None, solver=None, rest_seconds: float = 1.0, turn_seconds: float = 0.0,
            turn_seed: int = 0, progress: bool = True) -> AccuracyReport:
    """``track_sequence`` then ``solve_sequence`` (the gaze counted visible where the rig has
    eyeballs, ``rig.parts["eyeball_left"]``); with ``turn_seconds`` a ``turn_sequence`` that
    long (after its rest) is rendered and tracked too, in the same light, for the solver's
    turn calibration."""
    marks = track_sequence(rig, controls, heads, names, size=size, lighting=lighting, progress=progress)
    turning = None
    if turn_seconds > 0:
        n = int(round((turn_seconds + rest_seconds) * fps))
        tc, th, tn = turn_sequence(n, fps=fps, names=names, rest_seconds=rest_seconds, seed=turn_seed)
        turning = track_sequence(rig, tc, th, tn, size=size, lighting=lighting, progress=progress)
    eyes = "eyeball_left" in (getattr(rig, "parts", None) or {})
    return solve_sequence(marks, controls, heads, names, fps=fps, solver=solver, rest_seconds=rest_seconds,
                          gaze_visible=eyes, turning=turning)


def format_table(reports: dict[str, AccuracyReport]) -> str:
    """A markdown table: one row per control, MAE, correlation and signal-to-noise ratio per
    face (``r`` is "-" where the truth or the reading stayed constant; a control that never
    moved in the truth has its MAE in parentheses: it measures only false readings; an snr
    under ``VISIBLE_SNR`` is starred: not visible on that face), then per face the head's
    errors and how many of the visible controls that moved meet MAE <= 0.1 and r >= 0.9."""
    faces = list(reports)
    names = reports[faces[0]].names
    head = "| control | " + " | ".join(f"{f} MAE | {f} r | {f} snr" for f in faces) + " |"
    rule = "|---|" + "---:|---:|---:|" * len(faces)
    rows = [head, rule]
    for k, n in enumerate(names):
        cells = []
        for f in faces:
            r = reports[f]
            mae = f"{r.mae[k]:.3f}" if r.moved[k] else f"({r.mae[k]:.3f})"
            q = r.snr[k] if r.snr is not None else np.nan
            snr = "-" if not np.isfinite(q) else f"{q:.1f}" + ("" if q >= VISIBLE_SNR else "*")
            cells += [mae, "-" if not np.isfinite(r.corr[k]) else f"{r.corr[k]:.2f}", snr]
        rows.append(f"| {n} | " + " | ".join(cells) + " |")
    for f in faces:
        r = reports[f]
        seen = r.moved & r.visible
        ok = seen & (r.mae <= 0.1) & (np.nan_to_num(r.corr, nan=-1.0) >= 0.9)
        rows.append(f"\n{f}: {r.frames} frames ({r.seconds:.1f} s) compared, {r.lost} lost; head error mean "
                    f"yaw/pitch/roll {r.head_error[0]:.2f}/{r.head_error[1]:.2f}/{r.head_error[2]:.2f} deg, "
                    f"max {r.head_max[0]:.2f}/{r.head_max[1]:.2f}/{r.head_max[2]:.2f} deg; "
                    f"{int(seen.sum())} visible controls moved, {int(ok.sum())} of them meet MAE <= 0.1 and r >= 0.9")
    return "\n".join(rows)
