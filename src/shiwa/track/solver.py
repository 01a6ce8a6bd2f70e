"""Tracked landmarks -> shiwa controls, by analysis by synthesis on the rigged canonical face.

Per frame (``ExpressionSolver.solve``):

1. the head pose: a robust similarity from the rest points (the person's, after ``calibrate``;
   else the canonical face's) onto the tracked ones (``pose.fit_similarity``), weighted toward
   the points expressions move least, Tukey-reweighted so a moving mouth or brow loses its say;
2. the tracked points brought back into the rig frame, minus the rest points: the expression's
   displacement ``r`` (468 x 3, in units of the face size ``SolverBasis.face_size``);
3. gaze from the iris points where present: each iris centre's offset from its rest place, over
   the eye radius, read as the eyeball's turn (``asin``), gives the ``eyeLook*`` controls; the
   lids' follow of that gaze (``gaze_displacements``) is taken off ``r``;
4. the other controls ``c`` (``SOLVED_CONTROLS``) by bounded least squares::

       minimise  1/2 |B(j) c - r|^2_W + sum_k h_k (smoothness/2 (c_k - c_prev_k)^2 + sparsity c_k)
       subject to 0 <= c <= 1

   with ``B(j) = (1 - j) D + j D_open`` (each control's displacement blended between the jaw
   closed and the jaw wide open, ``j`` the jawOpen value; ``SolverBasis``), ``W`` the
   coordinates' weights and ``h_k`` the control's own data weight (``D_k^T W D_k``), so both
   priors are dimensionless: ``sparsity`` is about how far a lone control's value is pulled
   toward 0, ``smoothness`` the previous frame's weight against this frame's data. The normal
   equations of ``D`` and ``D_open`` are precomputed (``H(j)`` is a quadratic in ``j`` of three
   K x K matrices), the box is handled by a primal active-set method (``box_least_squares``)
   warm-started from the previous frame's active set, and ``j`` is re-read and the system
   re-solved once (``relinearise``).

``Solution.residual`` is the rms misfit of the points after the solve, in face sizes (the outer
eye corners' distance, points 33 and 263): each point's misfit is a distance with depth weighted
as in the solve. ``Solution.confidence`` falls with the residual and with the share of the
pose points the robust fit had to set aside.

A session should start with ``calibrate`` on a second of the person's resting face (the rest
shape of one face differs from the canonical one; without calibration that difference reads
as an expression). After a lost face call ``reset``: the next frame is solved without the
smoothness prior, so a face that comes back is not pulled toward where it left.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import ShiwaError
from ..runtime.controls import ARKIT_BLENDSHAPES
from .basis import GAZE_CONTROLS, UNSEEN_CONTROLS, SolverBasis, default_basis
from .pose import camera_points, fit_similarity, head_angles
from .tracker import IRIS_LEFT, IRIS_RIGHT, FaceLandmarks

__all__ = ["Solution", "ExpressionSolver", "SolverBasis", "default_basis", "box_least_squares",
           "UNSEEN_CONTROLS", "GAZE_CONTROLS"]

BLINK_HOLDS_GAZE = 0.5
"""Above this eyeBlink the iris is hidden by the lid: that eye's gaze keeps its last value."""
POSE_NOISE = 0.004
"""The tracker's point noise the pose fit expects at least, in face sizes (about 0.4 mm)."""
RESIDUAL_SCALE = 0.02
"""Residual (face sizes) at which the confidence has halved on account of the misfit."""


@dataclass(frozen=True)
class Solution:
    """One frame's reading.

    controls : ARKit-52 name -> value in [0, 1] (every name of
        ``shiwa.runtime.controls.ARKIT_BLENDSHAPES``; ``UNSEEN_CONTROLS`` are 0)
    head : (yaw, pitch, roll) radians, as ``shiwa.frame.Frame.head`` means them
    confidence : in [0, 1]
    residual : rms landmark misfit, in face sizes (``SolverBasis.face_size``: the outer eye
        corners' distance)
    """

    controls: dict[str, float]
    head: tuple[float, float, float]
    confidence: float
    residual: float


def box_least_squares(h: np.ndarray, g: np.ndarray, x0: np.ndarray | None = None, *, max_iter: int | None = None) -> np.ndarray:
    """argmin ``1/2 x^T h x - g^T x`` over ``0 <= x <= 1`` (``h`` (K, K) symmetric positive
    definite, ``g`` (K,)), by a primal active-set method from ``x0`` (clipped; its values at 0
    or 1 start on the bounds). Exact at convergence (the KKT conditions hold to rounding)."""
    k = len(g)
    x = np.zeros(k) if x0 is None else np.clip(np.asarray(x0, dtype=np.float64), 0.0, 1.0)
    lo = x <= 0.0
    hi = x >= 1.0
    x[lo] = 0.0
    x[hi] = 1.0
    tol = 1e-10 * max(1.0, float(np.abs(g).max(initial=0.0)))
    for _ in range(max_iter or 4 * k + 8):
        free = ~(lo | hi)
        if free.any():
            f = np.flatnonzero(free)
            rhs = g[f] - h[np.ix_(f, np.flatnonzero(hi))].sum(axis=1)
            xf = np.linalg.solve(h[np.ix_(f, f)], rhs)
            d = xf - x[f]
            below = xf < 0.0
            above = xf > 1.0
            if below.any() or above.any():
                # step toward the free optimum up to the first bound it crosses; fix that one
                with np.errstate(divide="ignore", invalid="ignore"):
                    alpha = np.where(below, -x[f] / d, np.where(above, (1.0 - x[f]) / d, np.inf))
                i = int(np.argmin(alpha))
                a = float(np.clip(alpha[i], 0.0, 1.0))
                x[f] += a * d
                j = f[i]
                if above[i]:
                    x[j], hi[j] = 1.0, True
                else:
                    x[j], lo[j] = 0.0, True
                np.clip(x, 0.0, 1.0, out=x)
                continue
            x[f] = xf
        grad = h @ x - g
        viol = np.where(lo, -grad, 0.0) + np.where(hi, grad, 0.0)
        i = int(np.argmax(viol))
        if viol[i] <= tol:
            return x
        lo[i] = hi[i] = False  # release the bound the gradient most wants to leave
    return x


class ExpressionSolver:
    """Tracked ``FaceLandmarks`` -> ``Solution`` (see the module).

    basis : the ``SolverBasis`` (default: ``default_basis()``, the canonical face)
    smoothness : weight of the previous frame's values against this frame's data (>= 0;
        0 solves every frame on its own)
    sparsity : pull of each control toward 0 (>= 0), about the value a lone control loses
    """

    def __init__(self, basis: SolverBasis | None = None, *, smoothness: float = 0.1, sparsity: float = 0.002):
        for name, v in (("smoothness", smoothness), ("sparsity", sparsity)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ShiwaError(f"{name}: expected a finite number >= 0, got {v!r}")
        if basis is None:
            basis = default_basis()
        if not isinstance(basis, SolverBasis):
            raise ShiwaError(f"expected a SolverBasis, got {type(basis).__name__}")
        self.basis = basis
        self.smoothness = float(smoothness)
        self.sparsity = float(sparsity)
        self.relinearise = True
        size = basis.face_size
        k = len(basis.controls)
        self._w = basis.point_weights.ravel()
        self._d0 = basis.displacements.reshape(k, -1) / size
        self._d1 = basis.open_displacements.reshape(k, -1) / size
        dw0 = self._d0 * self._w
        dw1 = self._d1 * self._w
        self._h00 = dw0 @ self._d0.T
        self._h01 = dw0 @ self._d1.T
        self._h01 = self._h01 + self._h01.T
        self._h11 = dw1 @ self._d1.T
        self._dw0, self._dw1 = dw0, dw1
        self._scale = np.maximum(np.diag(self._h00), 1e-12)  # h_k
        self._jaw = basis.controls.index("jawOpen") if "jawOpen" in basis.controls else None
        self._gaze = basis.gaze_displacements.reshape(len(basis.gaze_controls), -1) / size
        self._gaze_index = {c: i for i, c in enumerate(basis.gaze_controls)}
        self._pose_w = basis.pose_weights
        self._floor = POSE_NOISE * size
        self._neutral = basis.neutral.copy()
        self._iris_rest = np.zeros((2, 2))  # (right, left) x (x, y) offset from the eye centre, m
        self.reset()

    # -- state ----------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget the previous frame (after a lost face): no smoothness toward it, gaze anew."""
        self._prev = None
        self._prev_gaze = np.zeros(len(self.basis.gaze_controls))

    def calibrate(self, samples: Sequence[FaceLandmarks]) -> None:
        """Take the person's rest shape (and rest gaze) from ``samples``: frames of the resting
        face looking ahead (a second of video). Each is posed onto the current rest shape and
        brought into the rig frame; the rest shape becomes their per-coordinate median."""
        samples = list(samples)
        if not samples:
            raise ShiwaError("calibrate: expected at least one FaceLandmarks sample, got none")
        for s in samples:
            if not isinstance(s, FaceLandmarks):
                raise ShiwaError(f"calibrate: expected FaceLandmarks samples, got {type(s).__name__}")
        template = self.basis.neutral
        for _ in range(2):  # pose onto the canonical face, then onto the first estimate
            rig_pts = []
            for s in samples:
                cam = camera_points(s.mesh)
                fit = fit_similarity(template, cam, self._pose_w, noise_floor=self._floor)
                rig_pts.append((fit, fit.to_rig(cam), s))
            template = np.median(np.stack([p for _, p, _ in rig_pts]), axis=0)
        self._neutral = template
        irises = [self._iris_offsets(fit, s) for fit, _, s in rig_pts if s.has_iris]
        self._iris_rest = np.median(np.stack(irises), axis=0) if irises else np.zeros((2, 2))
        self.reset()

    # -- the solve ------------------------------------------------------------------------
    def _iris_offsets(self, fit, landmarks: FaceLandmarks) -> np.ndarray:
        """(2, 2) each iris centre's (x, y) offset from its eye centre, rig frame, metres."""
        pts = landmarks.points
        centres = np.stack([pts[IRIS_RIGHT][0], pts[IRIS_LEFT][0]])
        q = fit.to_rig(camera_points(centres))
        return q[:, :2] - self.basis.eye_centers[:, :2]

    def _gaze_values(self, fit, landmarks: FaceLandmarks, blink: tuple[float, float]) -> np.ndarray:
        out = self._prev_gaze.copy()
        if not landmarks.has_iris:
            return np.zeros_like(out)
        off = (self._iris_offsets(fit, landmarks) - self._iris_rest) / self.basis.eye_radius
        ang = np.arcsin(np.clip(off, -1.0, 1.0))  # (eye, (horizontal toward +X, vertical up))
        gh, gv = self.basis.gaze_angles
        for e, side in enumerate(("Right", "Left")):
            if blink[e] > BLINK_HOLDS_GAZE:
                continue
            h, v = ang[e]
            # toward +X is the subject's left: out for the left eye, in for the right
            out_v, in_v = (h, -h) if side == "Left" else (-h, h)
            for name, val in ((f"eyeLookOut{side}", out_v / gh), (f"eyeLookIn{side}", in_v / gh),
                              (f"eyeLookUp{side}", v / gv), (f"eyeLookDown{side}", -v / gv)):
                if name in self._gaze_index:
                    out[self._gaze_index[name]] = min(1.0, max(0.0, float(val)))
        return out

    def _system(self, j: float, r: np.ndarray):
        if self._jaw is None or not self.relinearise:
            return self._h00, self._dw0 @ r
        h = (1 - j) ** 2 * self._h00 + j * (1 - j) * self._h01 + j * j * self._h11
        g = (1 - j) * (self._dw0 @ r) + j * (self._dw1 @ r)
        return h, g

    def _controls(self, r: np.ndarray, prev: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """(c, the model's displacement) for the displacement ``r`` (flat, face sizes)."""
        s = self._scale
        reg = self.smoothness * s if prev is not None else np.zeros_like(s)
        ridge = 1e-6 * s
        x0 = prev
        j = 0.0 if prev is None or self._jaw is None else float(prev[self._jaw])
        for _ in range(2 if self.relinearise and self._jaw is not None else 1):
            h, g = self._system(j, r)
            h = h + np.diag(reg + ridge)
            g = g - self.sparsity * s
            if prev is not None:
                g = g + reg * prev
            c = box_least_squares(h, g, x0)
            x0 = c
            if self._jaw is None or abs(float(c[self._jaw]) - j) < 1e-3:
                break
            j = float(c[self._jaw])
        if self._jaw is not None and self.relinearise:
            j = float(c[self._jaw])
            model = ((1 - j) * c) @ self._d0 + (j * c) @ self._d1  # the jaw's own rows are equal
        else:
            model = c @ self._d0
        return c, model

    def solve(self, landmarks: FaceLandmarks) -> Solution:
        """The controls, head pose, confidence and residual of one tracked face."""
        if not isinstance(landmarks, FaceLandmarks):
            raise ShiwaError(f"expected FaceLandmarks, got {type(landmarks).__name__}")
        cam = camera_points(landmarks.mesh)
        fit = fit_similarity(self._neutral, cam, self._pose_w, noise_floor=self._floor)
        q = fit.to_rig(cam)
        r = ((q - self._neutral) / self.basis.face_size).ravel()

        names = self.basis.controls
        prev = self._prev
        blink = (0.0, 0.0)
        if prev is not None:
            blink = tuple(float(prev[names.index(n)]) if n in names else 0.0 for n in ("eyeBlinkRight", "eyeBlinkLeft"))
        gaze = self._gaze_values(fit, landmarks, blink)
        r_expr = r - gaze @ self._gaze
        c, model = self._controls(r_expr, prev)
        misfit = r_expr - model
        w = self._w
        residual = math.sqrt(float(w @ (misfit * misfit)) / (float(w.sum()) / 3.0))
        confidence = fit.inlier_fraction / (1.0 + (residual / RESIDUAL_SCALE) ** 2)
        self._prev = c
        self._prev_gaze = gaze

        controls = dict.fromkeys(ARKIT_BLENDSHAPES, 0.0)
        for n, v in zip(names, c.tolist()):
            controls[n] = min(1.0, max(0.0, v))
        for n, v in zip(self.basis.gaze_controls, gaze.tolist()):
            controls[n] = v
        return Solution(controls, head_angles(fit.rotation), float(min(1.0, max(0.0, confidence))), residual)
