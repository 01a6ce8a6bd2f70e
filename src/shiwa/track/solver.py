"""Tracked landmarks -> shiwa controls, by analysis by synthesis on the rigged canonical face.

Per frame (``ExpressionSolver.solve``):

1. the head pose (``pose.pose_face``): a robust similarity from the rest points (the person's,
   after ``calibrate``; else the canonical face's) onto the tracked ones, weighted toward the
   points expressions move least and Tukey-reweighted so a moving mouth or brow loses its say;
   then the camera's perspective undone (a pinhole of ``fov_y`` degrees magnifies the near
   points, which a turned head would otherwise show as an expression) and the pose refitted;
   after the first frame the fit starts from the last frame's (``pose_face``'s ``start``);
2. the tracked points brought back into the rig frame, minus the rest points: the expression's
   displacement ``r`` (468 x 3, in units of the face size ``SolverBasis.face_size``);
3. gaze from the iris points where present: each iris centre's offset from its rest place,
   over ``eye_radius * gaze_gains``, read as the eyeball's turn (``asin``), gives the
   ``eyeLook*`` controls (an eye shut in the last frame keeps its gaze: the lid drags the
   tracked iris down); the lids' follow of that gaze (``gaze_displacements``) is taken off ``r``;
4. the other controls ``c`` (``SOLVED_CONTROLS``) by bounded least squares::

       minimise  1/2 |B(j) c - r|^2_W + sum_k h_k (smoothness/2 (c_k - c_prev_k)^2 + sparsity c_k)
       subject to 0 <= c <= 1

   with ``B(j) = (1 - j) D + j D_open`` (each control's displacement blended between the jaw
   closed and the jaw wide open, ``j`` the jawOpen value; ``SolverBasis``), ``W`` the
   coordinates' weights and ``h_k`` the control's own data weight (``D_k^T W D_k``), so both
   priors are dimensionless: ``sparsity`` is about how far a lone control's value is pulled
   toward 0, ``smoothness`` the previous frame's weight against this frame's data. The normal
   equations of ``D`` and ``D_open`` are precomputed (``H(j)`` is a quadratic in ``j`` of three
   K x K matrices; the data enter only through ``D W r`` and ``D_open W r``), the box is
   handled by a primal active-set method (``box_least_squares``) warm-started from the previous
   frame's solution, and where the solve moves ``j`` by more than ``RELINEARISE_STEP`` the
   system is blended at the new ``j`` and solved again (``relinearise``).

``Solution.residual`` is the rms misfit of the points after the solve, in face sizes (the outer
eye corners' distance, points 33 and 263): each point's misfit is a distance with depth weighted
as in the solve (``basis.Z_WEIGHT``). ``Solution.confidence`` falls with the residual and with
the share of the pose points the robust fit had to set aside.

A session should start with ``calibrate`` on a second of the person's resting face looking at
the camera (the rest shape of one face differs from the canonical one; without calibration that
difference reads as an expression; the rest head pose becomes the zero of ``Solution.head``).
After a lost face call ``reset``: the next frame is solved without the smoothness prior, so a
face that comes back is not pulled toward where it left (a gap, not a jump).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.linalg.lapack import dposv as _dposv

from ..errors import ShiwaError
from ..runtime.controls import ARKIT_BLENDSHAPES
from .basis import GAZE_CONTROLS, UNSEEN_CONTROLS, SolverBasis, default_basis
from .pose import DEFAULT_FOV_Y, head_angles, pose_face
from .tracker import IRIS_LEFT, IRIS_RIGHT, N_MESH, FaceLandmarks
from .turns import TurnCorrection

__all__ = ["Solution", "ExpressionSolver", "SolverBasis", "default_basis", "box_least_squares",
           "UNSEEN_CONTROLS", "GAZE_CONTROLS"]

BLINK_HOLDS_GAZE = 0.5
"""Above this eyeBlink the iris is hidden by the lid: that eye's gaze keeps its last value."""
POSE_NOISE = 0.004
"""The tracker's point noise the pose fit expects at least, in face sizes (about 0.4 mm)."""
GAZE_DEADBAND = 0.06
"""Gaze control values below this read as 0, those above twice this as they are, a ramp
between: the tracked iris wanders by up to a millimetre with the head's turn."""
RELINEARISE_STEP = 0.02
"""The jaw opening a solve may move before the system is re-blended at the new opening and
solved again (the blend's error grows with the square of the move)."""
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


def _spd_solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a^-1 b`` for a symmetric positive definite ``a``: LAPACK's Cholesky solve called
    directly (``np.linalg.solve``'s checks cost more than the solve at this size), with the
    general solve where the Cholesky factor fails."""
    _, x, info = _dposv(a, b)
    return x if info == 0 else np.linalg.solve(a, b)


def box_least_squares(h: np.ndarray, g: np.ndarray, x0: np.ndarray | None = None, *, max_iter: int | None = None) -> np.ndarray:
    """argmin ``1/2 x^T h x - g^T x`` over ``0 <= x <= 1`` (``h`` (K, K) symmetric positive
    definite, ``g`` (K,)), by a primal active-set method from ``x0`` (clipped; its values at 0
    or 1 start on the bounds). Exact at convergence (the KKT conditions hold to rounding)."""
    k = len(g)
    x = np.zeros(k) if x0 is None else np.minimum(np.maximum(np.asarray(x0, dtype=np.float64), 0.0), 1.0)
    lo = x <= 0.0
    hi = x >= 1.0
    x[lo] = 0.0
    x[hi] = 1.0
    tol = 1e-10 * max(1.0, float(np.abs(g).max(initial=0.0)))
    released = False
    for _ in range(max_iter or 4 * k + 8):
        free = ~(lo | hi)
        if free.any():
            f = np.flatnonzero(free)
            hf = h.take(f, axis=0)
            xf = _spd_solve(hf.take(f, axis=1), g.take(f) - hf @ hi)
            below = xf < 0.0
            above = xf > 1.0
            if below.any() or above.any():
                # step toward the free optimum up to the first bound it crosses; fix that one
                d = xf - x[f]
                with np.errstate(divide="ignore", invalid="ignore"):
                    alpha = np.where(below, -x[f] / d, np.where(above, (1.0 - x[f]) / d, np.inf))
                i = int(np.argmin(alpha))
                a = min(1.0, max(0.0, float(alpha[i])))
                x[f] += a * d
                j = f[i]
                if above[i]:
                    x[j], hi[j] = 1.0, True
                else:
                    x[j], lo[j] = 0.0, True
                np.maximum(x, 0.0, out=x)
                np.minimum(x, 1.0, out=x)
                continue
            x[f] = xf
        grad = h @ x - g
        viol = np.where(lo, -grad, 0.0) + np.where(hi, grad, 0.0)
        worst = float(viol.max(initial=0.0))
        if worst <= tol:
            return x
        # release the bounds the gradient wants to leave: all of them on the first round (a
        # warm start's active set is mostly right, so this saves rounds), then one at a time
        # (the most violated), which is what guarantees the method ends
        out = viol > tol if not released else viol >= worst
        released = True
        lo[out] = False
        hi[out] = False
    return x


def _deadband(v: float) -> float:
    d = GAZE_DEADBAND
    return 0.0 if v <= d else (2.0 * (v - d) if v < 2.0 * d else v)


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
        self.fov_y: float | None = DEFAULT_FOV_Y
        """The camera's vertical field of view, degrees, for undoing the perspective (a nearer
        point looks bigger; a turned head is otherwise misread); None: weak perspective."""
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
        self._scale = np.maximum(np.diag(self._h00), 1e-12)  # h_k
        self._jaw = basis.controls.index("jawOpen") if "jawOpen" in basis.controls else None
        self._gaze = basis.gaze_displacements.reshape(len(basis.gaze_controls), -1) / size
        gw = self._gaze * self._w
        self._gwg = gw @ self._gaze.T
        self._dg0 = dw0 @ self._gaze.T  # (K, 8): the gaze's lid motion seen through the data term
        self._dg1 = dw1 @ self._gaze.T
        # the products each frame needs of its displacement r and of its solution, one matrix
        # each: [D W; D_open W; G W] r, and [(1 - j) c, j c, gaze] [D; D_open; G]
        self._project = np.concatenate([dw0, dw1, gw])
        self._model = np.concatenate([self._d0, self._d1, self._gaze])
        self._gaze_index = {c: i for i, c in enumerate(basis.gaze_controls)}
        self._iris_span = basis.eye_radius * np.array(basis.gaze_gains)  # (2,): an iris's offset per unit sine
        self._index = {c: i for i, c in enumerate(basis.controls)}
        self._pose_w = basis.pose_weights
        self._floor = POSE_NOISE * size
        self._neutral = basis.neutral.copy()
        self._iris_rest = np.zeros((2, 2))  # (right, left) x (x, y) offset from the eye centre, m
        self._rest_rotation = np.eye(3)
        self.turns: TurnCorrection | None = None
        """The face's turn calibration (``calibrate_turns``), or None."""
        self.reset()

    # -- state ----------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget the previous frame (after a lost face): no smoothness toward it, gaze anew."""
        self._prev = None
        self._prev_model = None  # (468, 3) m: the last frame's expression, for its depths
        self._prev_gaze = np.zeros(len(self.basis.gaze_controls))
        self._prev_blink = (0.0, 0.0)
        self._prev_fit = None  # the last frame's pose: the next frame's fit starts from it

    def calibrate(self, samples: Sequence[FaceLandmarks]) -> None:
        """Take the person's rest shape (and rest gaze) from ``samples``: frames of the resting
        face looking ahead (a second of video). Each is posed onto the current rest shape and
        brought into the rig frame; the rest shape becomes their per-coordinate median, and
        their mean head rotation becomes the head's zero (later head angles are relative to
        it)."""
        samples = list(samples)
        if not samples:
            raise ShiwaError("calibrate: expected at least one FaceLandmarks sample, got none")
        for s in samples:
            if not isinstance(s, FaceLandmarks):
                raise ShiwaError(f"calibrate: expected FaceLandmarks samples, got {type(s).__name__}")
        self.reset()  # a resting face: no last expression for the points' depths
        self.turns = None  # measured from the old rest shape
        template = self.basis.neutral
        for _ in range(2):  # pose onto the canonical face, then onto the first estimate
            rig_pts, last = [], None
            for s in samples:  # each fit starts from the one before, as the solve's do
                fit, q = self._posed(s, template, last)
                rig_pts.append((fit, q, s))
                last = fit
            template = np.median(np.stack([p[:N_MESH] for _, p, _ in rig_pts]), axis=0)
        self._neutral = template
        # the rest pose is the person's "looking ahead": head angles are read relative to it
        mean = np.mean([fit.rotation for fit, _, _ in rig_pts], axis=0)
        u, _, vt = np.linalg.svd(mean)
        self._rest_rotation = u @ np.diag([1.0, 1.0, np.linalg.det(u @ vt)]) @ vt
        irises = [self._iris_offsets(p) for _, p, s in rig_pts if s.has_iris]
        self._iris_rest = np.median(np.stack(irises), axis=0) if irises else np.zeros((2, 2))
        self.reset()

    def calibrate_turns(self, samples: Sequence[FaceLandmarks]) -> TurnCorrection:
        """Learn how this face's tracked rest shape changes as the head turns, from ``samples``:
        frames of the resting face (no expression, looking ahead) while the head turns slowly
        left and right and up and down (a few seconds, at least ``turns.MIN_TURN_DEG`` each
        way). Call after ``calibrate``. Later frames have the change at their head angles taken
        off before the solve (``turns.TurnCorrection``); returns the correction."""
        samples = list(samples)
        for s in samples:
            if not isinstance(s, FaceLandmarks):
                raise ShiwaError(f"calibrate_turns: expected FaceLandmarks samples, got {type(s).__name__}")
        self.turns = None
        self.reset()
        angles, offsets = [], []
        iris = bool(samples) and all(s.has_iris for s in samples)
        rest = self._rest_points(iris)
        last = None
        for s in samples:  # each fit starts from the one before, as the solve's do
            fit, q = self._posed(s, self._neutral, last)
            last = fit
            angles.append(head_angles(fit.rotation @ self._rest_rotation.T))
            off = q[:len(rest)] - rest
            if iris:  # an iris's five points move as its centre (the gaze reads the centre only)
                off[IRIS_RIGHT] = off[IRIS_RIGHT][0]
                off[IRIS_LEFT] = off[IRIS_LEFT][0]
            offsets.append(off)
        self.turns = TurnCorrection.fit(np.array(angles), np.array(offsets) if offsets else np.zeros((0, len(rest), 3)))
        self.reset()
        return self.turns

    def _rest_points(self, iris: bool) -> np.ndarray:
        """(468 or 478, 3) the rest shape, each iris's five points at its rest centre."""
        if not iris:
            return self._neutral
        eyes = self.basis.eye_centers.copy()
        eyes[:, :2] += self._iris_rest
        eyes[:, 2] += self.basis.eye_radius  # pose_face sets an iris's depth to its eye's front
        return np.concatenate([self._neutral, np.repeat(eyes[:1], 5, axis=0), np.repeat(eyes[1:], 5, axis=0)])

    # -- the solve ------------------------------------------------------------------------
    def _posed(self, landmarks: FaceLandmarks, template: np.ndarray, start=None):
        """(fit, (478 or 468, 3) points in the rig frame): ``pose.pose_face`` with the last
        frame's expression for the points' depths (and, given ``start``, from the last frame's
        fit), less the turn calibration's change of the rest shape at the fitted head angles
        (where there is one)."""
        fit, q = pose_face(landmarks.points, landmarks.image_size, template, self._pose_w, fov_y=self.fov_y,
                           noise_floor=self._floor, eye_centers=self.basis.eye_centers,
                           eye_radius=self.basis.eye_radius, expression=self._prev_model, start=start)
        if self.turns is not None:
            off = self.turns.offsets(head_angles(fit.rotation @ self._rest_rotation.T))
            n = min(len(off), len(q))
            q = q.copy()
            q[:n] -= off[:n]
        return fit, q

    def _iris_offsets(self, rig_points: np.ndarray) -> np.ndarray:
        """(2, 2) each iris centre's (x, y) offset from its eye centre, rig frame, metres."""
        centres = rig_points[[IRIS_RIGHT.start, IRIS_LEFT.start], :2]  # each iris's first point, its centre
        return centres - self.basis.eye_centers[:, :2]

    def _gaze_values(self, rig_points: np.ndarray, blink: tuple[float, float]) -> np.ndarray:
        out = self._prev_gaze.copy()
        if len(rig_points) <= N_MESH:
            return np.zeros_like(out)
        off = (self._iris_offsets(rig_points) - self._iris_rest) / self._iris_span
        ang = np.arcsin(np.minimum(np.maximum(off, -1.0), 1.0))  # (eye, (horizontal toward +X, vertical up))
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
                    out[self._gaze_index[name]] = _deadband(min(1.0, max(0.0, float(val))))
        return out

    def _hessian(self, j: float) -> np.ndarray:
        """The data term's normal matrix ``B(j)^T W B(j)`` (K, K) at jaw opening ``j``."""
        if self._jaw is None or not self.relinearise:
            return self._h00
        return (1 - j) ** 2 * self._h00 + j * (1 - j) * self._h01 + j * j * self._h11

    def _controls(self, g0: np.ndarray, g1: np.ndarray, prev: np.ndarray | None, start: np.ndarray | None = None):
        """(c, j, the data term's h and g at j) for the projections ``g0 = D W r`` and
        ``g1 = D_open W r`` of the displacement ``r``; ``prev`` the last frame's values (the
        smoothness prior), ``start`` a warm start."""
        s = self._scale
        reg = self.smoothness * s if prev is not None else np.zeros_like(s)
        diag = reg + 1e-6 * s
        lin = -self.sparsity * s + (reg * prev if prev is not None else 0.0)
        x0 = start if start is not None else prev
        relin = self.relinearise and self._jaw is not None
        j = 0.0 if x0 is None or not relin else float(x0[self._jaw])
        for _ in range(2 if relin else 1):
            h = self._hessian(j)
            g = (1 - j) * g0 + j * g1 if relin else g0
            hp = h.copy()
            hp.flat[:: len(hp) + 1] += diag
            c = box_least_squares(hp, g + lin, x0)
            x0 = c
            if not relin or abs(float(c[self._jaw]) - j) < RELINEARISE_STEP:
                break
            j = float(c[self._jaw])
        if relin and float(c[self._jaw]) != j:
            j = float(c[self._jaw])
            h = self._hessian(j)
            g = (1 - j) * g0 + j * g1
        return c, j, h, g

    def solve(self, landmarks: FaceLandmarks) -> Solution:
        """The controls, head pose, confidence and residual of one tracked face."""
        if not isinstance(landmarks, FaceLandmarks):
            raise ShiwaError(f"expected FaceLandmarks, got {type(landmarks).__name__}")
        fit, q = self._posed(landmarks, self._neutral, self._prev_fit)
        r = ((q[:N_MESH] - self._neutral) / self.basis.face_size).ravel()

        # the lids' share of the gaze (gaze_displacements) is taken off the data before the solve
        prev = self._prev
        k = len(self._scale)
        proj = self._project @ r  # the data term's projections: all the solve needs of r
        g0r, g1r, gwr = proj[:k], proj[k : 2 * k], proj[2 * k :]
        # the gaze is read with the last frame's blink (a closing lid drags the tracked iris
        # down, so a shut eye keeps its gaze) and read again only if this frame's blink
        # crosses the threshold the other way
        blink = self._prev_blink
        gaze = self._gaze_values(q, blink)
        c, j, h, g = self._controls(g0r - self._dg0 @ gaze, g1r - self._dg1 @ gaze, prev)
        now = tuple(float(c[self._index[n]]) if n in self._index else 0.0 for n in ("eyeBlinkRight", "eyeBlinkLeft"))
        if any((a > BLINK_HOLDS_GAZE) != (b > BLINK_HOLDS_GAZE) for a, b in zip(now, blink)):
            regaze = self._gaze_values(q, now)
            if np.abs(regaze - gaze).max(initial=0.0) > 0.01:
                gaze = regaze
                c, j, h, g = self._controls(g0r - self._dg0 @ gaze, g1r - self._dg1 @ gaze, prev, start=c)
        self._prev_blink = now
        # |r - G^T gaze - B(j) c|^2_W without forming the misfit
        rr = float((r * self._w) @ r) - 2.0 * float(gaze @ gwr) + float(gaze @ self._gwg @ gaze)
        sq = max(0.0, rr - 2.0 * float(c @ g) + float(c @ h @ c))
        residual = math.sqrt(sq / (float(self._w.sum()) / 3.0))
        confidence = fit.inlier_fraction / (1.0 + (residual / RESIDUAL_SCALE) ** 2)
        self._prev = c
        if self._jaw is not None and self.relinearise:
            weights = np.concatenate([(1 - j) * c, j * c, gaze])  # the jaw's own rows are equal
        else:
            weights = np.concatenate([c, np.zeros_like(c), gaze])
        self._prev_model = (weights @ self._model).reshape(-1, 3) * self.basis.face_size
        self._prev_gaze = gaze
        self._prev_fit = fit

        controls = dict.fromkeys(ARKIT_BLENDSHAPES, 0.0)
        controls.update(zip(self.basis.controls, np.clip(c, 0.0, 1.0).tolist()))
        controls.update(zip(self.basis.gaze_controls, gaze.tolist()))
        return Solution(controls, head_angles(fit.rotation @ self._rest_rotation.T), float(min(1.0, max(0.0, confidence))), residual)
