"""Test vectors shared by the Python reference and the web viewer's TypeScript.

``shiwa testvectors --out FILE`` writes one JSON file with the reference values of the
run-time math (``shiwa.blend`` and ``shiwa.runtime.fields``): the blending functions
(eq. 7-9) on a grid of ``(v, n, order)``, a wrinkle region's displacement ``D(n_s)``
(eq. 4-5) for several ``n_s``, time weights ``R(t; n_t)`` (eq. 6), and whole frames
(muscle and wrinkle morphs, then linear blend skinning) of a small synthetic rig for several
activations; and the One-Euro filter of tracked faces (``shiwa.track.filter``) on noisy
steps. The viewer's unit tests (``web/test/unit``) recompute every value from the
same inputs and compare to 1e-6 relative.

The synthetic rig is built here from a seeded generator, so the file is deterministic.
Arrays are written as flat lists of float64 (row-major) and lengths are given separately.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..atomic import write_atomic
from ..blend import blend
from ..errors import ExportError
from ..runtime.actuators import JOINTS
from ..runtime.fields import JointDrive, MuscleField, RigRuntime, Skeleton, WrinkleField

__all__ = ["synthetic_runtime", "reference_vectors", "write_test_vectors", "cli_testvectors", "runtime_to_json"]

VERSION = 1

_BLEND_V = (0.0, 1e-3, 0.05, 0.1, 0.25, 1.0 / 3.0, 0.5, 0.6, 0.75, 0.9, 0.999, 1.0)
_BLEND_N = (-1.0, -0.9, -0.5, -0.1, 0.0, 0.3, 1.0, 2.5, 10.0)
_BLEND_ORDERS = (1, 2, 3, 4)
_NS = (-1.0, -0.5, 0.0, 0.7, 3.0)
_NT = (-0.5, 0.0, 1.0, 4.0)
_T = (0.0, 0.1, 0.37, 0.5, 0.8, 1.0)


def synthetic_runtime(seed: int = 0) -> RigRuntime:
    """A small rig on a 9 x 7 grid in the x-y plane (z = a gentle bulge), metres.

    Two muscles, three wrinkle regions (two overlap, so some vertices sit in two regions, the
    most the glTF export allows), the six joints of ``actuators.JOINTS`` with random skin
    weights on the jaw, and four drives (jaw opening, left lid, left gaze, a second jaw axis).
    """
    rng = np.random.default_rng(seed)
    nx, ny = 9, 7
    xs, ys = np.meshgrid(np.linspace(-0.06, 0.06, nx), np.linspace(-0.08, 0.08, ny))
    z = 0.08 - 4.0 * (xs**2 + ys**2)
    rest = np.stack([xs.ravel(), ys.ravel(), z.ravel()], axis=1)
    faces = []
    for j in range(ny - 1):
        for i in range(nx - 1):
            a = j * nx + i
            faces += [(a, a + 1, a + nx + 1), (a, a + nx + 1, a + nx)]
    faces = np.asarray(faces, dtype=np.int64)
    n_vertices = len(rest)

    def sparse(k: int) -> np.ndarray:
        return np.sort(rng.choice(n_vertices, size=k, replace=False)).astype(np.int64)

    muscles = []
    for name in ("frontalis_inner_left", "zygomaticus_major_right"):
        idx = sparse(20)
        muscles.append(MuscleField(name, idx, rng.normal(scale=0.004, size=(len(idx), 3))))

    def region(name, idx, drivers, *, order, n_s, order_t, n_t):
        k = len(idx)
        normal = rng.normal(size=(k, 3))
        normal /= np.linalg.norm(normal, axis=1, keepdims=True)
        return WrinkleField(
            name,
            drivers,
            idx,
            rng.uniform(0.0, 1.0, size=k),
            rng.normal(scale=0.001, size=k),
            rng.normal(scale=0.001, size=k),
            rng.normal(scale=0.001, size=k),
            rng.uniform(0.2, 1.0, size=k),
            normal,
            rng.normal(scale=0.0005, size=(k, 3)),
            order=order,
            n_s=n_s,
            order_t=order_t,
            n_t=n_t,
        )

    top = np.flatnonzero(rest[:, 1] > 0.0)  # the upper half of the grid
    left = np.flatnonzero((rest[:, 1] > 0.02) & (rest[:, 0] < 0.0))
    low = np.flatnonzero(rest[:, 1] < -0.03)
    wrinkles = (
        region("forehead", top, {"frontalis_inner_left": 1.0}, order=2, n_s=0.0, order_t=2, n_t=0.0),
        region("brow_left", left, {"frontalis_inner_left": 0.6, "zygomaticus_major_right": 0.7}, order=3, n_s=0.5, order_t=1, n_t=1.5),
        region("cheek_right", low, {"zygomaticus_major_right": 1.3}, order=1, n_s=-0.4, order_t=2, n_t=-0.3),
    )

    names = JOINTS
    parents = tuple(-1 if n == "head" else 0 for n in names)
    pivots = np.array(
        [[0.0, -0.05, 0.0], [0.0, -0.03, 0.02], [0.03, 0.02, 0.05], [-0.03, 0.02, 0.05], [0.03, 0.03, 0.06], [-0.03, 0.03, 0.06]]
    )
    joints = np.zeros((n_vertices, 4), dtype=np.int64)
    weights = np.zeros((n_vertices, 4))
    weights[:, 0] = 1.0
    jaw_rows = np.flatnonzero(rest[:, 1] < 0.0)
    w_jaw = rng.uniform(0.0, 1.0, size=len(jaw_rows))
    joints[jaw_rows, 1] = names.index("jaw")
    weights[jaw_rows, 0] = 1.0 - w_jaw
    weights[jaw_rows, 1] = w_jaw
    lid_rows = np.flatnonzero((rest[:, 1] > 0.04) & (rest[:, 0] > 0.02))
    joints[lid_rows, 2] = names.index("lid_upper_left")
    weights[lid_rows, 2] = 0.5
    weights[lid_rows, 0] -= 0.5
    eye_rows = np.flatnonzero((rest[:, 1] > 0.0) & (rest[:, 1] < 0.04) & (rest[:, 0] > 0.02))
    joints[eye_rows, 3] = names.index("eye_left")
    weights[eye_rows, 3] = 0.25
    weights[eye_rows, 0] -= 0.25
    skeleton = Skeleton(names, parents, pivots, joints, weights)
    drives = (
        JointDrive("jaw", "jaw", np.array([1.0, 0.0, 0.0]), 0.35),
        JointDrive("jaw", "jaw", np.array([0.0, 0.6, 0.8]), 0.05),
        JointDrive("eyelid_left", "lid_upper_left", np.array([1.0, 0.0, 0.0]), 0.6),
        JointDrive("eye_look_up_left", "eye_left", np.array([-1.0, 0.0, 0.0]), 0.3),
    )
    return RigRuntime(rest, faces, tuple(muscles), wrinkles, skeleton, drives)


def _flat(a) -> list[float]:
    return [float(x) for x in np.asarray(a, dtype=np.float64).ravel()]


def runtime_to_json(rt: RigRuntime) -> dict:
    """The rig's run-time data as JSON-ready lists (the viewer's ``RigData`` layout)."""
    sk = rt.skeleton
    return {
        "vertexCount": int(len(rt.rest_vertices)),
        "rest": _flat(rt.rest_vertices),
        "muscles": [
            {"name": m.name, "indices": [int(i) for i in m.indices], "displacement": _flat(m.displacement)} for m in rt.muscles
        ],
        "wrinkles": [
            {
                "name": w.name,
                "drivers": {k: float(v) for k, v in w.drivers.items()},
                "indices": [int(i) for i in w.indices],
                "v": _flat(w.v),
                "restOffset": _flat(w.rest_offset),
                "targetLo": _flat(w.target_lo),
                "targetHi": _flat(w.target_hi),
                "weight": _flat(w.weight),
                "normal": _flat(w.normal),
                "shift": _flat(w.shift),
                "order": int(w.order),
                "nS": float(w.n_s),
                "orderT": int(w.order_t),
                "nT": float(w.n_t),
            }
            for w in rt.wrinkles
        ],
        "skeleton": {
            "names": list(sk.names),
            "parents": [int(p) for p in sk.parents],
            "pivots": _flat(sk.pivots),
            "joints": [int(j) for j in sk.joints.ravel()],
            "weights": _flat(sk.weights),
        },
        "drives": [{"actuator": d.actuator, "joint": d.joint, "axis": _flat(d.axis), "angle": float(d.angle)} for d in rt.drives],
    }


def _frames(rt: RigRuntime) -> list[dict]:
    """Activations (and n_s / n_t / head options) covering each path of the evaluator."""
    cases: list[dict] = [
        {"activations": {}},
        {"activations": {"frontalis_inner_left": 1.0}},
        {"activations": {"frontalis_inner_left": 0.4, "zygomaticus_major_right": 0.7}},
        {"activations": {"frontalis_inner_left": 0.9}, "n_s": 2.0, "n_t": -0.5},
        {"activations": {"frontalis_inner_left": 0.6, "zygomaticus_major_right": 0.3}, "n_s": {"forehead": -0.8, "brow_left": 4.0}, "n_t": {"cheek_right": 2.0}},
        {"activations": {"jaw": 0.8}},
        {"activations": {"jaw": 0.5, "eyelid_left": 1.0, "eye_look_up_left": 0.6, "zygomaticus_major_right": 1.0}},
        {"activations": {"frontalis_inner_left": 0.3, "jaw": 0.2}, "head": [0.3, -0.2, 0.1]},
        {"activations": {"frontalis_inner_left": 1.0, "zygomaticus_major_right": 1.0, "jaw": 1.0, "eyelid_left": 0.5}, "n_s": -1.0, "n_t": 0.0, "head": [-0.5, 0.1, 0.0]},
    ]
    out = []
    for case in cases:
        x = rt.evaluate(case["activations"], n_s=case.get("n_s"), n_t=case.get("n_t"), head=case.get("head"))
        morphed = rt.morphed(case["activations"], n_s=case.get("n_s"), n_t=case.get("n_t"))
        out.append({**case, "morphed": _flat(morphed), "vertices": _flat(x)})
    return out


def _controls_section() -> dict | None:
    """The controls map and resolved examples, when ``shiwa.runtime.controls`` is available."""
    try:
        from ..runtime import controls
    except ImportError:
        return None
    table = {name: {a: float(c) for a, c in m.items()} for name, m in controls.CONTROL_MAP.items()}
    names = sorted(table)
    rng = np.random.default_rng(7)
    examples = []
    for _ in range(12):
        pick = rng.choice(len(names), size=min(4, len(names)), replace=False)
        values = {names[i]: float(np.round(rng.uniform(0.0, 1.0), 6)) for i in pick}
        examples.append({"controls": values, "actuators": {k: float(v) for k, v in controls.resolve(values).items()}})
    return {"map": table, "examples": examples}


def _timeline_section() -> dict | None:
    """The demo timeline and its frames at irregular times, when ``shiwa.anim.timeline`` exists."""
    try:
        from ..anim.timeline import demo_timeline, timeline_from_dict
    except ImportError:
        return None
    return {"demo": _timeline_samples(demo_timeline()), "mixed": _timeline_samples(timeline_from_dict(_MIXED_TIMELINE))}


# n_s / n_t as numbers and per-region mappings, a head turn, blend orders 1 and 2, a hold.
_MIXED_TIMELINE = {
    "format": "shiwa-timeline",
    "version": 1,
    "keyframes": [
        {"time": 0.0, "controls": {"AU1": 0.2}, "n_s": 0.5, "head": [0.0, 0.0, 0.0]},
        {"time": 1.0, "controls": {"AU1": 1.0, "AU12": 0.5}, "n_s": 2.0, "n_t": {"forehead_left": 1.0},
         "head": [0.2, -0.1, 0.05], "transition": {"kind": "blend", "n_t": 2.0, "order": 1}},
        {"time": 2.5, "controls": {"AU12": 1.0}, "n_s": {"forehead_left": -0.5}, "n_t": {"forehead_left": 3.0}, "transition": "hold"},
        {"time": 3.0, "controls": {}, "n_s": {"forehead_left": 1.5}},
    ],
}


def _timeline_samples(tl) -> dict:
    times = [float(t) for t in np.linspace(-0.5, tl.duration + 0.5, 97)]
    samples = []
    for t in times:
        f = tl.at(t)
        samples.append(
            {
                "time": t,
                "controls": {k: float(v) for k, v in f.controls.items()},
                "n_s": _param(f.n_s),
                "n_t": _param(f.n_t),
                "head": None if f.head is None else [float(x) for x in f.head],
            }
        )
    return {"timeline": tl.to_dict(), "samples": samples}


def _live_link_csv(seed: int = 3) -> str:
    """A short synthetic Live Link Face take (the app's header, 30 fps timecodes crossing a
    second boundary, head and eye angles)."""
    from ..anim.capture import LIVE_LINK_FACE_COLUMNS

    rng = np.random.default_rng(seed)
    lines = [",".join(LIVE_LINK_FACE_COLUMNS)]
    for i in range(40):
        frame = 20 + i
        code = f"14:07:{12 + frame // 30:02d}:{frame % 30:02d}.{(i * 37) % 1000:03d}"
        cells = [code, "61"]
        for name in LIVE_LINK_FACE_COLUMNS[2:]:
            if name in ("HeadYaw", "HeadPitch", "HeadRoll", "LeftEyeYaw", "LeftEyePitch", "LeftEyeRoll", "RightEyeYaw", "RightEyePitch", "RightEyeRoll"):
                cells.append(f"{rng.uniform(-0.4, 0.4):.6f}")
            else:
                cells.append(f"{rng.uniform(0.0, 1.0) if rng.uniform() < 0.4 else 0.0:.6f}")
        lines.append(",".join(cells))
    return "\n".join(lines) + "\n"


def _capture_section() -> dict | None:
    """A Live Link Face CSV and what ``load_capture`` reads from it, at irregular times."""
    try:
        from ..anim.capture import load_capture
    except ImportError:
        return None
    import tempfile

    text = _live_link_csv()
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "take.csv"
        path.write_text(text)
        cap = load_capture(path)
    times = [float(t) for t in np.linspace(-0.1, cap.duration + 0.1, 61)]
    samples = []
    for t in times:
        f = cap.at(t)
        samples.append({"time": t, "controls": {k: float(v) for k, v in f.controls.items()},
                        "head": None if f.head is None else [float(x) for x in f.head]})
    return {"csv": text, "fps": float(cap.fps), "times": [float(t) for t in cap.times], "samples": samples}


def _bare_runtime(rt: RigRuntime) -> RigRuntime:
    """The same mesh with no muscles, no wrinkle regions and only the head joint."""
    n = len(rt.rest_vertices)
    joints = np.zeros((n, 4), dtype=np.int64)
    weights = np.zeros((n, 4))
    weights[:, 0] = 1.0
    skeleton = Skeleton(("head",), (-1,), np.zeros((1, 3)), joints, weights)
    return RigRuntime(rt.rest_vertices, rt.faces, (), (), skeleton, ())


def _rig_glb(rt: RigRuntime, **options) -> str | None:
    """The synthetic rig as ``shiwa.export.gltf`` writes it (base64, with ``export_gltf``'s
    ``options``), for the viewer's loader."""
    try:
        from .gltf import export_gltf
    except ImportError:
        return None
    import base64
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        path = export_gltf(rt, Path(d) / "synthetic.glb", **options)
        return base64.b64encode(Path(path).read_bytes()).decode("ascii")


_JSON_CAPTURE = {
    "fps": 25,
    "frames": [
        {"jawOpen": 0.2, "AU1": 0.1},
        {"jawOpen": 0.4, "head": [0.0, 0.1, 0.0]},
        {"controls": {"mouthSmileLeft": 0.7, "AU1": 0.9}, "head": [0.2, -0.1, 0.05]},
        {"jawOpen": 0.0, "AU1": 1.0},
        {"time": 0.3, "controls": {"browInnerUp": 0.5}, "head": [-0.1, 0.0, 0.3]},
    ],
}


def _json_capture_section() -> dict | None:
    """A plain JSON capture and what ``load_capture`` reads from it."""
    try:
        from ..anim.capture import load_capture
    except ImportError:
        return None
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "take.json"
        path.write_text(json.dumps(_JSON_CAPTURE))
        cap = load_capture(path)
    samples = []
    for t in np.linspace(-0.05, cap.duration + 0.05, 41):
        f = cap.at(float(t))
        samples.append({"time": float(t), "controls": {k: float(v) for k, v in f.controls.items()},
                        "head": None if f.head is None else [float(x) for x in f.head]})
    return {"data": _JSON_CAPTURE, "fps": float(cap.fps), "times": [float(t) for t in cap.times], "samples": samples}


def _one_euro_section(seed: int = 5) -> dict | None:
    """Noisy steps through ``shiwa.track.filter.OneEuro`` (no gap restarts: the viewer's filter
    has none), with uneven ``dt`` and a ``dt`` of 0 that primes the filter again, for the
    viewer's ``OneEuro``."""
    try:
        from ..track.filter import OneEuro, OneEuroSettings
    except ImportError:
        return None
    rng = np.random.default_rng(seed)
    cases = []
    for (min_cutoff, beta, d_cutoff), channels, step in (((1.5, 0.3, 1.0), 2, 1 / 60), ((2.0, 0.5, 1.0), 3, 1 / 30),
                                                         ((0.8, 0.2, 1.0), 3, 1 / 30), ((4.0, 5.0, 2.0), 1, 1 / 120)):
        n = 40
        dt = step * rng.uniform(0.5, 1.5, n)
        dt[n // 2] = 0.0
        level = np.where(np.arange(n) < n // 3, 0.1, 0.8)[:, None] * rng.uniform(0.5, 1.0, channels)
        x = level + rng.normal(0.0, 0.03, (n, channels))
        f = OneEuro(channels, OneEuroSettings(min_cutoff, beta, d_cutoff), max_gap=None)
        y = np.array([f.filter(x[i], float(dt[i])) for i in range(n)])
        cases.append({"minCutoff": min_cutoff, "beta": beta, "dCutoff": d_cutoff, "channels": channels,
                      "dt": _flat(dt), "x": _flat(x), "y": _flat(y)})
    return {"cases": cases}


def _param(value):
    if value is None or isinstance(value, (int, float)):
        return value
    return {k: float(v) for k, v in value.items()}


def reference_vectors(seed: int = 0) -> dict:
    """All the reference values, as a JSON-ready dict (see the module docstring)."""
    blend_cases = []
    v = np.asarray(_BLEND_V)
    for order in _BLEND_ORDERS:
        for n in _BLEND_N:
            blend_cases.append({"n": n, "order": order, "v": list(_BLEND_V), "r": _flat(blend(v, n, order=order))})
    rt = synthetic_runtime(seed)
    wrinkle_cases = []
    for w in rt.wrinkles:
        for n_s in _NS:
            wrinkle_cases.append({"region": w.name, "n_s": n_s, "displacement": _flat(w.compute_displacement(n_s))})
    time_cases = []
    for w in rt.wrinkles:
        for n_t in _NT:
            time_cases.append({"region": w.name, "n_t": n_t, "order_t": w.order_t, "t": list(_T), "r": [w.time_weight(t, n_t) for t in _T]})
    activation_cases = []
    for acts in ({"frontalis_inner_left": 0.5}, {"frontalis_inner_left": 0.9, "zygomaticus_major_right": 0.8}, {"zygomaticus_major_right": 0.2}):
        activation_cases.append({"activations": acts, "t": {w.name: w.activation(acts) for w in rt.wrinkles}})
    out = {
        "version": VERSION,
        "tolerance": {"relative": 1e-6},
        "blend": blend_cases,
        "rig": runtime_to_json(rt),
        "wrinkleDisplacement": wrinkle_cases,
        "timeWeight": time_cases,
        "regionActivation": activation_cases,
        "frames": _frames(rt),
    }
    controls_section = _controls_section()
    if controls_section is not None:
        out["controls"] = controls_section
    glb = _rig_glb(rt)
    if glb is not None:
        out["glb"] = glb
        out["glbBare"] = _rig_glb(_bare_runtime(rt))
        out["glbLean"] = _rig_glb(rt, positions="int16", viewer_data=False)  # positions on the grid
    capture_section = _capture_section()
    if capture_section is not None:
        out["capture"] = capture_section
    json_capture = _json_capture_section()
    if json_capture is not None:
        out["captureJson"] = json_capture
    timeline_section = _timeline_section()
    if timeline_section is not None:
        out["timeline"] = timeline_section
    one_euro = _one_euro_section()
    if one_euro is not None:
        out["oneEuro"] = one_euro
    return out


def write_test_vectors(path, *, seed: int = 0) -> Path:
    """Write :func:`reference_vectors` as JSON to ``path`` (atomically); return the path."""
    path = Path(path)
    if path.exists() and path.is_dir():
        raise ExportError(f"expected a file path for the test vectors, got the folder {path}")
    text = json.dumps(reference_vectors(seed), separators=(",", ":"), allow_nan=False)
    return write_atomic(path, text.encode("utf-8"))


def cli_testvectors(args) -> int:
    path = write_test_vectors(args.out)
    print(f"wrote {path}")
    # the expression solver's vectors for its TypeScript port, beside them
    from ..track.vectors import write_solver_vectors

    solver_path = write_solver_vectors(Path(path).with_name("solver_vectors.json"))
    print(f"wrote {solver_path}")
    return 0
