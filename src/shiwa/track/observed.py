"""The basis as the tracker sees it: shiwa faces rendered under each control, then tracked.

The geometric basis (``basis.basis_from_rig``) says where each control moves the rig's
vertices; the tracker, reading an image, does not report those vertices but its own guess of
the 468 points, and it sees some motions much less than the geometry holds (on the canonical
face, whose eyes are skin, a blink moves its lid points a fifth as far; brows, drawn only by
shading, barely move at all; motions toward the camera are weak). Analysis by synthesis
therefore takes the basis from the tracker's own readings of shiwa's renders: for each face
(the built-in head and the canonical face), the rest face and each control at 0.5 and 1 are
rendered (front camera, default lighting, 640 x 480), tracked, posed onto the canonical rest
points (``pose.fit_similarity``), and each control's displacement is the least-squares slope
through the origin of the tracked displacement over the two weights, averaged over the faces.
``open_displacements`` add the geometric basis's change under the open jaw to the observed
rows (the jaw-open variants are not rendered: they would double the cost). The gaze gains
(``SolverBasis.gaze_gains``) compare the tracked iris centres' moves under the gaze controls
with the eye turn's, on the faces that have eyeballs (the built-in head; the canonical face's
eyes are skin, and the iris points the tracker gives there are guesses).

``python -m shiwa.track.observed`` (``make solver-basis``) writes the shipped
``track/data/observed_basis.npz``; it needs the ``render`` and ``track`` extras and takes a
few minutes on a CPU. Rebuild it when the rig's muscles change: its ``key`` records the
source it was built from.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..errors import ShiwaError
from .basis import SolverBasis, canonical_face_paths, geometric_basis, observed_basis_path, save_basis
from .pose import pose_face
from .tracker import IRIS_LEFT, IRIS_RIGHT

__all__ = ["OBSERVED_WEIGHTS", "observe_basis", "main"]

OBSERVED_WEIGHTS = (0.5, 1.0)
"""The control values rendered for each control."""
SIZE = (640, 480)
ICT_DIR = Path(__file__).resolve().parents[3].parent / "shared" / "data" / "meshes" / "ict-facekit"
"""The ICT-FaceKit generic head beside the checkout (``../shared``): ``--faces ...,ict`` adds it
as a third identity where it is present (not by default: measured on the accuracy sequences it
changed the mean correlation by under 0.02, see docs/benchmarks.md); the shipped basis never
needs it at run time."""


def ict_face_paths(folder: Path = ICT_DIR) -> tuple[Path, Path] | None:
    """(mesh, landmarks) of the ICT-FaceKit head in ``folder``, or None where it is absent."""
    mesh, marks = folder / "generic_neutral_mesh.obj", folder / "landmarks.json"
    return (mesh, marks) if mesh.is_file() and marks.is_file() else None


def _tracked(tracker, image, template, geo: SolverBasis, floor: float):
    """The tracked points in the rig frame (478, 3), posed as the solver poses them, or None."""
    lm = tracker.track(image)
    if lm is None:
        return None
    _, pts = pose_face(lm.points, lm.image_size, template, geo.pose_weights, noise_floor=floor,
                       eye_centers=geo.eye_centers, eye_radius=geo.eye_radius)
    return pts if lm.has_iris else None


def _gaze_turn(name: str, w: float, geo: SolverBasis) -> tuple[int, int, float]:
    """(eye 0 right / 1 left, axis 0 horizontal toward +X / 1 vertical up, iris offset the
    turn gives at gain 1, metres) of gaze control ``name`` at ``w``."""
    eye = 1 if name.endswith("Left") else 0
    gh, gv = geo.gaze_angles
    if "Up" in name or "Down" in name:
        turn = w * gv * (1.0 if "Up" in name else -1.0)
        return eye, 1, geo.eye_radius * float(np.sin(turn))
    outward = 1.0 if eye == 1 else -1.0  # out is toward +X for the left eye
    turn = w * gh * (outward if "Out" in name else -outward)
    return eye, 0, geo.eye_radius * float(np.sin(turn))


def observe_basis(rigs: Sequence, *, geometric: SolverBasis | None = None, progress: bool = True) -> SolverBasis:
    """The basis from tracked renders of each rig in ``rigs`` (see the module). The gaze
    gains come from the rigs with eyeballs (``parts["eyeball_left"]``) only."""
    from tqdm import tqdm

    from ..frame import Frame
    from ..render.cli import render_frames
    from .tracker import N_MESH, FaceTracker

    geo = geometric if geometric is not None else geometric_basis()
    names = list(geo.controls) + list(geo.gaze_controls)
    frames = [Frame({})] + [Frame({n: w}) for n in names for w in OBSERVED_WEIGHTS]
    floor = 0.004 * geo.face_size
    total = np.zeros((len(names), *geo.neutral.shape))
    count = np.zeros(len(names))
    gain_num, gain_den = np.zeros(2), np.zeros(2)
    bar = tqdm(total=len(rigs) * len(frames), desc="observed basis", unit="render", disable=not progress)
    for rig in rigs:
        has_eyes = "eyeball_left" in rig.parts
        with FaceTracker(video=False) as tracker:
            images = render_frames(rig, frames, size=SIZE, samples=1, paint=True)
            rest = _tracked(tracker, next(images), geo.neutral, geo, floor)
            bar.update()
            if rest is None:
                raise ShiwaError("observed basis: expected the tracker to find the rest face in its render, got none")
            iris_rest = np.stack([rest[IRIS_RIGHT][0], rest[IRIS_LEFT][0]])
            for i, name in enumerate(names):
                num = np.zeros_like(rest[:N_MESH])
                den = 0.0
                for w in OBSERVED_WEIGHTS:
                    pts = _tracked(tracker, next(images), rest[:N_MESH], geo, floor)
                    bar.update()
                    if pts is None:
                        continue
                    num += w * (pts[:N_MESH] - rest[:N_MESH])
                    den += w * w
                    if has_eyes and name in geo.gaze_controls:
                        eye, axis, expected = _gaze_turn(name, w, geo)
                        seen = pts[IRIS_LEFT if eye else IRIS_RIGHT][0][axis] - iris_rest[eye, axis]
                        gain_num[axis] += seen * expected
                        gain_den[axis] += expected * expected
                if den:
                    total[i] += num / den
                    count[i] += 1
    bar.close()
    if (count == 0).any():
        lost = [n for n, c in zip(names, count) if c == 0]
        raise ShiwaError(f"observed basis: expected every control's renders tracked, lost {lost}")
    obs = total / count[:, None, None]
    k = len(geo.controls)
    disp, gaze = obs[:k], obs[k:]
    gains = tuple(float(n / d) if d > 0 and n > 0 else 1.0 for n, d in zip(gain_num, gain_den))
    return SolverBasis(
        controls=geo.controls,
        neutral=geo.neutral,
        displacements=disp,
        open_displacements=disp + (geo.open_displacements - geo.displacements),
        gaze_controls=geo.gaze_controls,
        gaze_displacements=gaze,
        point_weights=geo.point_weights,
        pose_weights=geo.pose_weights,
        eye_centers=geo.eye_centers,
        eye_radius=geo.eye_radius,
        gaze_angles=geo.gaze_angles,
        face_size=geo.face_size,
        gaze_gains=gains,
        key=geo.key,
    )


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description="Build the solver's observed basis from tracked renders of shiwa faces.")
    p.add_argument("--out", default=str(observed_basis_path()), help="the .npz to write (default: the shipped one)")
    p.add_argument("--faces", default=None,
                   help="the faces to render, comma-separated among builtin, canonical and (where ../shared "
                        "holds it) ict; default builtin,canonical")
    args = p.parse_args(argv)
    from ..render.cli import load_rig

    ict = ict_face_paths()
    makers = {"builtin": load_rig, "canonical": lambda: load_rig(*canonical_face_paths())}
    if ict is not None:
        makers["ict"] = lambda: load_rig(*ict)
    faces = [f.strip() for f in (args.faces or "builtin,canonical").split(",") if f.strip()]
    unknown = [f for f in faces if f not in makers]
    if unknown or not faces:
        raise ShiwaError(f"--faces: expected names among {sorted(makers)}, got {args.faces!r}"
                         + ("" if ict is not None else f" (the ICT head is not at {ICT_DIR})"))
    rigs = [makers[f]() for f in faces]
    b = observe_basis(rigs)
    save_basis(args.out, b, dtype=np.float32)
    print(f"wrote {args.out} ({len(b.controls)} controls, gaze gains {b.gaze_gains}, key {b.key})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
