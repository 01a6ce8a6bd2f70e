"""Per-frame vertex normals of a rig, exact, in one compiled pass.

A vertex normal is the normalised sum of the area-weighted normals ``(x_b - x_a) x (x_c - x_a)``
of the faces around the vertex (its *fan*), as ``shiwa.mesh.vertex_normals`` computes it. A
frame sorts the rows (vertices in the streaming order) into five kinds, by what moved in
their fan, and one pass over the rows (``_frame_kernel``) writes every normal:

- **rest**: nothing in the fan moved; the rest normal.
- **morph**: only stored morph fields (muscles, wrinkles at their stored ``n_s``) moved it.
  A face normal is bilinear in its corners, so with coefficients ``c_i`` (activations, or the
  time weights of eq. 6) the sum is a polynomial of degree two,
  ``acc_rest + sum_i c_i L_i + sum_i c_i^2 Q_ii + sum_{i<j} c_i c_j Q_ij``, streamed from
  terms precomputed per field and per overlapping pair of fields.
- **rigid**: every fan vertex is fully on one turned joint (weight 1), so the fan turned
  rigidly: the morph sum, turned by the joint's rotation ``R``.
- **band**: the fan has partial weights on one joint that turns about a fixed axis ``a``,
  and no morph moved it. With ``x = r + w (R - I)(r - p)`` and
  ``M = R - I = sin(t) K + (1 - cos(t)) K^2`` (``K = [a]x``, Rodrigues), a face's normal is
  ``r_ba x r_ca + (M s_ba) x r_ca + r_ba x (M s_ca) + (M s_ba) x (M s_ca)`` with
  ``s_v = w_v (r_v - p)``. The last term is ``cof(M) (s_ba x s_ca)``, and for ``M = R - I``
  the cofactor matrix is ``2 (1 - cos(t)) a a^T`` (``M`` flattens the plane across ``a`` by
  ``2 sin(t/2)`` and sends ``a`` to zero), so the sum is
  ``acc_rest + sin(t) T1 + (1 - cos(t)) T2`` with ``T1 = (K s_ba) x r_ca + r_ba x (K s_ca)``
  and ``T2 = (K^2 s_ba) x r_ca + r_ba x (K^2 s_ca) + 2 a (a . (s_ba x s_ca))``: two stored
  vectors a row.
- **exact**: anything else (a wrinkle at another ``n_s``, a band that a morph moves too, a
  joint turning about two axes with partial weights): the faces around those rows are
  recomputed from the positions, each face once, in a pass before the rows.

The terms are stored in float32. For float32 normals (the default: a unit vector needs no
more, and every consumer, the renderer, glTF, the viewer, takes float32) they are summed in
float32 too, within about 1e-6 of a recompute in float64; float64 normals (an ``out`` of that
type) are summed in float64, from the same float32 terms, so they are no closer than that
where terms were used (``shiwa.mesh.vertex_normals`` recomputes everything in float64).
Copies to the output go through ``memcpy``, and every row array is read flat, so each loop
is a stream the compiler vectorises.
"""

from __future__ import annotations

import numba
import numpy as np
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

from .blocks import NORMAL_DTYPES, Blocks, check_normals_out

__all__ = ["FrameNormals"]

_REST, _MORPH, _EXACT = 0, 1, 2
_RIGID, _BAND = 16, 64  # + the joint's index
_TILE = 2048  # rows summed together in a small buffer that stays in cache
_FLAGS = {"nsz", "arcp", "contract", "afn", "reassoc"}  # no assumptions about NaN or infinity


@intrinsic
def _copy(typingctx, dst, dst_at, src, src_at, count):  # pragma: no cover
    """``dst[dst_at:dst_at + count] = src[src_at:src_at + count]`` for flat arrays of one type,
    by ``memcpy``: a copy loop writes each cache line after first reading it, ``memcpy`` does
    not, and takes about half the time once the data is out of cache."""
    if not (isinstance(dst, types.Array) and isinstance(src, types.Array) and dst.dtype == src.dtype):
        return None

    def codegen(context, builder, signature, args):
        d, d_at, s, s_at, n = args
        d_arr = context.make_array(signature.args[0])(context, builder, d)
        s_arr = context.make_array(signature.args[2])(context, builder, s)
        size = context.get_abi_sizeof(context.get_data_type(signature.args[0].dtype))
        cgutils.raw_memcpy(builder, builder.gep(d_arr.data, [d_at]), builder.gep(s_arr.data, [s_at]), n, size)
        return context.get_dummy_value()

    return types.void(dst, types.intp, src, types.intp, types.intp), codegen


@numba.njit(cache=True, boundscheck=False, fastmath=_FLAGS)
def _frame_kernel(out, rest_n, acc_rest, run_lo, run_hi, run_code, run_off, run_bptr, run_blk, blk_lo, blk_hi,
                  blk_off, blk_coef, terms, rot, axes, band_joints, jpar, jterms, x, ex_faces, ex_slots,
                  ex_acc, tile, inv, inv32, single, stage):  # pragma: no cover
    # (compiled; every normals test runs it, coverage does not see it). Every per-row array is
    # read flat, three (or six) numbers a row, so that each term block is one stream, summed
    # into ``tile`` by a plain vectorised multiply-add.
    for j in band_joints:
        _joint_params(rot[j], axes[j], jpar[j])
    # exact rows: each face around them once, its normal added to those of its corners that
    # are exact rows (``ex_slots``: the row's place in ``ex_acc``, or -1)
    ex_acc[:] = 0.0
    xf = x.reshape(-1)
    for f in range(ex_faces.shape[0]):
        a, b, c = 3 * ex_faces[f, 0], 3 * ex_faces[f, 1], 3 * ex_faces[f, 2]
        px, py, pz = xf[a], xf[a + 1], xf[a + 2]
        ux, uy, uz = xf[b] - px, xf[b + 1] - py, xf[b + 2] - pz
        vx, vy, vz = xf[c] - px, xf[c + 1] - py, xf[c + 2] - pz
        nx, ny, nz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
        for e in range(3):
            q = ex_slots[f, e]
            if q >= 0:
                ex_acc[3 * q] += nx
                ex_acc[3 * q + 1] += ny
                ex_acc[3 * q + 2] += nz
    of, rf, af, tf = out.reshape(-1), rest_n.reshape(-1), acc_rest.reshape(-1), terms.reshape(-1)
    for k in range(run_lo.shape[0]):
        lo, hi, code = run_lo[k], run_hi[k], run_code[k]
        if code == _REST:
            _copy(of, 3 * lo, rf, 3 * lo, 3 * (hi - lo))
        else:
            for t0 in range(lo, hi, _TILE):
                t1 = min(t0 + _TILE, hi)
                m = t1 - t0
                acc = tile[:3 * m]
                rest = af[3 * t0:3 * t1]
                if code == _EXACT:
                    q = 3 * (run_off[k] + t0 - lo)
                    for e in range(3 * m):
                        acc[e] = ex_acc[q + e]
                elif code >= _BAND:
                    j = code - _BAND
                    s, c1 = jpar[j, 0], jpar[j, 1]
                    jt = jterms.reshape(-1)[6 * (run_off[k] + t0 - lo):6 * (run_off[k] + t1 - lo)]
                    for i in range(m):
                        acc[3 * i] = rest[3 * i] + s * jt[6 * i] + c1 * jt[6 * i + 3]
                        acc[3 * i + 1] = rest[3 * i + 1] + s * jt[6 * i + 1] + c1 * jt[6 * i + 4]
                        acc[3 * i + 2] = rest[3 * i + 2] + s * jt[6 * i + 2] + c1 * jt[6 * i + 5]
                else:
                    for e in range(3 * m):
                        acc[e] = rest[e]
                    for e in range(run_bptr[k], run_bptr[k + 1]):  # the blocks that meet this run
                        b = run_blk[e]
                        a = max(blk_lo[b], t0)
                        z = min(blk_hi[b], t1)
                        if a < z:
                            c = blk_coef[b]
                            src = 3 * (blk_off[b] + a - blk_lo[b])
                            dst = acc[3 * (a - t0):3 * (z - t0)]
                            term = tf[src:src + 3 * (z - a)]
                            for i in range(3 * (z - a)):
                                dst[i] += c * term[i]
                    if code != _MORPH:  # rigid rows: the morph sums, turned
                        j = code - _RIGID
                        r00, r01, r02 = rot[j, 0, 0], rot[j, 0, 1], rot[j, 0, 2]
                        r10, r11, r12 = rot[j, 1, 0], rot[j, 1, 1], rot[j, 1, 2]
                        r20, r21, r22 = rot[j, 2, 0], rot[j, 2, 1], rot[j, 2, 2]
                        for i in range(m):
                            ax, ay, az = acc[3 * i], acc[3 * i + 1], acc[3 * i + 2]
                            acc[3 * i] = r00 * ax + r01 * ay + r02 * az
                            acc[3 * i + 1] = r10 * ax + r11 * ay + r12 * az
                            acc[3 * i + 2] = r20 * ax + r21 * ay + r22 * az
                _write_units(stage, acc, m, inv, inv32, single)  # in cache, then copied out
                _copy(of, 3 * t0, stage, 0, 3 * m)


@numba.njit(inline="always", fastmath=_FLAGS)
def _write_units(dst, acc, m, inv, inv32, single):  # pragma: no cover
    """``dst`` (flat, three numbers a row): the ``m`` sums ``acc`` normalised; a zero sum (a
    vertex in no face, or only degenerate ones) gives (0, 0, 1), as ``mesh.vertex_normals``.
    For float32 normals (``single``) the root is taken in float32, where it vectorises fully
    (``x ** -0.5``), on the squared length scaled by 1e12 (m^2 -> mm^2, far from float32's
    limits); sums under 1e-20 m^2 count as zero there."""
    if single:
        big = np.float32(1e6)
        for i in range(m):
            ax, ay, az = acc[3 * i] * big, acc[3 * i + 1] * big, acc[3 * i + 2] * big
            inv32[i] = max(ax * ax + ay * ay + az * az, np.float32(1e-28))
        for i in range(m):
            inv32[i] = inv32[i] ** np.float32(-0.5)
        for i in range(m):
            n = inv32[i] * np.float32(1e6)
            zero = inv32[i] >= np.float32(1e14)
            dst[3 * i] = 0.0 if zero else acc[3 * i] * n
            dst[3 * i + 1] = 0.0 if zero else acc[3 * i + 1] * n
            dst[3 * i + 2] = 1.0 if zero else acc[3 * i + 2] * n
    else:
        for i in range(m):
            ax, ay, az = acc[3 * i], acc[3 * i + 1], acc[3 * i + 2]
            inv[i] = 1.0 / np.sqrt(max(ax * ax + ay * ay + az * az, 1e-300))
        for i in range(m):
            dst[3 * i] = acc[3 * i] * inv[i]
            dst[3 * i + 1] = acc[3 * i + 1] * inv[i]
            dst[3 * i + 2] = acc[3 * i + 2] * inv[i] + (1.0 if inv[i] >= 1e150 else 0.0)


@numba.njit(inline="always", fastmath=_FLAGS)
def _joint_params(rot, axis, par):  # pragma: no cover
    """``par``: ``(sin t, 1 - cos t)`` of a turn ``rot`` by ``t`` about ``axis``."""
    par[0] = 0.5 * (axis[0] * (rot[2, 1] - rot[1, 2]) + axis[1] * (rot[0, 2] - rot[2, 0])
                    + axis[2] * (rot[1, 0] - rot[0, 1]))
    par[1] = 0.5 * (3.0 - rot[0, 0] - rot[1, 1] - rot[2, 2])


def _scatter(faces: np.ndarray, per_face: np.ndarray, n: int, rows: np.ndarray | None = None):
    """Sum ``per_face (f, k)`` onto the faces' vertices: ``(vertices, sums)``, over every
    vertex of the faces, or over ``rows`` only (sorted) where given."""
    if rows is None:
        rows, local = np.unique(faces, return_inverse=True)
        local = local.reshape(-1)
        keep = slice(None)
    else:
        pos = np.full(n, -1, dtype=np.int64)
        pos[rows] = np.arange(len(rows))
        local = pos[faces.reshape(-1)]
        keep = local >= 0
        local = local[keep]
    sums = np.empty((len(rows), per_face.shape[1]))
    for c in range(per_face.shape[1]):
        sums[:, c] = np.bincount(local, weights=np.repeat(per_face[:, c], 3)[keep], minlength=len(rows))
    return rows, sums


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.stack([a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1], a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                     a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]], axis=1)


class _Terms:
    """Morph terms ``L_i``, ``Q_ii`` and ``Q_ij`` as row blocks into one float32 array."""

    def __init__(self, rest, faces, fields, blocks_of) -> None:
        n, n_f = len(rest), len(faces)
        r_ba, r_ca = rest[faces[:, 1]] - rest[faces[:, 0]], rest[faces[:, 2]] - rest[faces[:, 0]]
        chunks, self.index = [], {}
        self.ring = {}  # field -> the rows whose fan it moves (those of its L term)
        size = 0

        def add(key, face_ids, per_face):
            nonlocal size
            rows, sums = _scatter(faces[face_ids], per_face, n)
            b = blocks_of(rows, sums)
            self.index[key] = (b.starts, b.stops, b.offsets + size)
            chunks.append(b.data.astype(np.float32))
            size += len(b.data)
            return rows

        face_sets, diffs = {}, {}
        for name, idx, d in fields:
            moved = np.zeros(n, dtype=bool)
            moved[idx] = True
            ids = np.flatnonzero(moved[faces].any(axis=1))
            full = np.zeros((n, 3))
            full[idx] = d
            sub = faces[ids]
            d_ba, d_ca = full[sub[:, 1]] - full[sub[:, 0]], full[sub[:, 2]] - full[sub[:, 0]]
            self.ring[name] = add(("L", name), ids, _cross(d_ba, r_ca[ids]) + _cross(r_ba[ids], d_ca))
            add(("Q", name), ids, _cross(d_ba, d_ca))
            face_sets[name], diffs[name] = ids, (d_ba, d_ca)
        names = [name for name, _, _ in fields]
        where = np.full(n_f, -1, dtype=np.int64)
        for i, a in enumerate(names):
            where[:] = -1
            where[face_sets[a]] = np.arange(len(face_sets[a]))
            for b in names[i + 1:]:
                common = face_sets[b][where[face_sets[b]] >= 0]
                if common.size == 0:
                    continue
                (a_ba, a_ca), (b_ba, b_ca) = diffs[a], diffs[b]
                pa, pb = where[common], np.searchsorted(face_sets[b], common)
                q = _cross(a_ba[pa], b_ca[pb]) + _cross(b_ba[pb], a_ca[pa])
                if np.any(q):
                    add(("P", a, b), common, q)
        self.data = np.concatenate(chunks) if chunks else np.zeros((0, 3), np.float32)

    def pair(self, a: str, b: str):
        return ("P", a, b) if ("P", a, b) in self.index else ("P", b, a) if ("P", b, a) in self.index else None


class _Joint:
    """One non-root joint's rows: ``rigid`` (the whole fan at weight 1), ``band`` (partial
    weights in the fan) and, for a joint turning about one axis, the band's terms."""

    def __init__(self, j, rest, faces, weight, pivot, axes) -> None:
        n = len(rest)
        self.index = j
        on = weight[faces]
        touching = np.zeros(n, dtype=bool)
        touching[faces[(on > 0).any(axis=1)]] = True
        partial = np.zeros(n, dtype=bool)
        partial[faces[~(on == 1.0).all(axis=1)]] = True
        self.rigid = np.flatnonzero(touching & ~partial)
        self.band = np.flatnonzero(touching & partial)
        self.touching = touching
        axes = [np.asarray(a, dtype=np.float64) for a in axes]
        single = bool(axes) and all(np.linalg.norm(np.cross(axes[0], a)) < 1e-12 for a in axes)
        self.axis = axes[0] / np.linalg.norm(axes[0]) if single else None
        self.terms = None
        if self.axis is not None and self.band.size:
            member = np.zeros(n, dtype=bool)
            member[self.band] = True
            ids = np.flatnonzero(member[faces].any(axis=1))
            sub = faces[ids]
            s = weight[:, None] * (rest - pivot)
            r_ba, r_ca = rest[sub[:, 1]] - rest[sub[:, 0]], rest[sub[:, 2]] - rest[sub[:, 0]]
            s_ba, s_ca = s[sub[:, 1]] - s[sub[:, 0]], s[sub[:, 2]] - s[sub[:, 0]]
            a = np.broadcast_to(self.axis, s_ba.shape)

            def k(v):
                return _cross(a, v)

            t1 = _cross(k(s_ba), r_ca) + _cross(r_ba, k(s_ca))
            t2 = _cross(k(k(s_ba)), r_ca) + _cross(r_ba, k(k(s_ca)))
            # (M u) x (M v) = cof(M) (u x v), and for M = R - I, cof(M) = 2 (1 - cos t) a a^T:
            # the third term joins the second
            t2 += 2.0 * (_cross(s_ba, s_ca) @ self.axis)[:, None] * self.axis
            _, sums = _scatter(sub, np.hstack([t1, t2]), n, rows=self.band)
            self.terms = sums.astype(np.float32)


class FrameNormals:
    """The normals of a ``StreamEvaluator``'s frames (see the module's docstring)."""

    def __init__(self, ev) -> None:
        rt = ev.runtime
        v, f = rt.rest_vertices, rt.faces
        self._ev = ev
        self.n = len(v)
        self.faces = f
        self._rest32 = ev.rest_normals.astype(np.float32)
        self._acc_rest = ev.rest_sums.astype(np.float32)
        fields = [(m.name, m.indices, m.displacement) for m in rt.muscles]
        fields += [(w.name, w.indices, w.displacement()) for w in rt.wrinkles]
        self.terms = _Terms(v, f, fields, Blocks.from_sparse)
        sk = rt.skeleton
        self.joints = {j: _Joint(j, v, f, w, sk.pivots[j], [d.axis for d in rt.drives if d.joint == sk.names[j]])
                       for j, w in sk.joint_weights().items()}
        self._jterm_offset, chunks, size = {}, [], 0
        for j, joint in self.joints.items():
            if joint.terms is not None:
                self._jterm_offset[j] = size
                chunks.append(joint.terms)
                size += len(joint.terms)
        self._jterms = np.concatenate(chunks) if chunks else np.zeros((1, 6), np.float32)
        self._rot = np.repeat(np.eye(3)[None], max(len(sk.names), 1), axis=0)
        self._axes = np.zeros((max(len(sk.names), 1), 3))
        for j, joint in self.joints.items():
            if joint.axis is not None:
                self._axes[j] = joint.axis
        self._inv, self._inv32 = np.empty(_TILE), np.empty(_TILE, np.float32)
        # the sums' type follows the normals': float32 sums of float32 terms, or float64
        self._tile = {np.dtype(t): np.empty(3 * _TILE, dtype=t) for t in NORMAL_DTYPES}
        self._jpars = {np.dtype(t): np.zeros((max(len(sk.names), 1), 2), dtype=t) for t in NORMAL_DTYPES}
        self._stage = {np.dtype(t): np.empty(3 * _TILE, dtype=t) for t in NORMAL_DTYPES}
        self._rest_normals = {np.dtype(np.float32): self._rest32, np.dtype(np.float64): ev.rest_normals}
        self._plans: dict = {}

    # -- a frame's plan (cached per set of moved fields) --------------------------------------
    def _plan(self, morphs: tuple, custom: tuple, joints: tuple) -> "_Plan":
        key = (morphs, custom, joints)
        plan = self._plans.get(key)
        if plan is None:
            if len(self._plans) >= 128:
                self._plans.clear()
            plan = self._plans[key] = _Plan.build(self, morphs, custom, joints)
        return plan

    def plan_counts(self, activations, *, n_s=None) -> dict:
        """How many rows of each kind (rest, morph, rigid, band, exact) a frame has."""
        x, touched, _ = self._ev.positions(activations, n_s=n_s)
        self.frame(x, touched)
        return dict(self._last.counts)

    def frame(self, x: np.ndarray, touched, out: np.ndarray | None = None) -> np.ndarray:
        """(V, 3) unit normals of positions ``x`` (bind pose), given the positions' list of
        ``(blocks, coefficient, key)``: key a field name (stored morph), ``("n_s", name)``
        (a wrinkle at another ``n_s``) or ``("joint", j)`` (coefficient: its rotation)."""
        if check_normals_out(out, self.n) is None:
            out = np.empty((self.n, 3), dtype=np.float32)
        coefs, custom, joints = {}, [], []
        for _, c, key in touched:
            if isinstance(key, str):
                coefs[key] = c
            elif key[0] == "n_s":
                custom.append(key[1])
            else:
                joints.append(key[1])
                self._rot[key[1]] = c
        plan = self._last = self._plan(tuple(sorted(coefs)), tuple(sorted(custom)), tuple(sorted(joints)))
        c = np.ones(len(plan.morphs) + 1)
        for i, name in enumerate(plan.morphs):
            c[i] = coefs[name]
        blk_coef = (c[plan.term_i] * c[plan.term_j])[plan.blk_term].astype(out.dtype)
        t = out.dtype
        _frame_kernel(out, self._rest_normals[t], self._acc_rest, plan.run_lo, plan.run_hi, plan.run_code,
                      plan.run_off, plan.run_bptr, plan.run_blk, plan.blk_lo, plan.blk_hi, plan.blk_off, blk_coef,
                      self.terms.data, self._rot, self._axes, plan.band_joints, self._jpars[t], self._jterms, x,
                      plan.ex_faces, plan.ex_slots, plan.ex_acc, self._tile[t], self._inv, self._inv32,
                      t == np.float32, self._stage[t])
        return out


class _Plan:
    """A frame's rows as runs of one kind each, and the active morph terms' blocks."""

    def __init__(self, **kw) -> None:
        self.__dict__.update(kw)

    @staticmethod
    def build(fn: FrameNormals, morphs: tuple, custom: tuple, joints: tuple) -> "_Plan":
        terms = fn.terms
        keys, ti, tj = [], [], []
        none = len(morphs)  # the index of the coefficient 1
        for i, name in enumerate(morphs):
            keys += [("L", name), ("Q", name)]
            ti += [i, i]
            tj += [none, i]
        for i, a in enumerate(morphs):
            for j in range(i + 1, len(morphs)):
                key = terms.pair(a, morphs[j])
                if key is not None:
                    keys.append(key)
                    ti.append(i)
                    tj.append(j)
        lo, hi, off, which = [], [], [], []
        for t, key in enumerate(keys):
            s, e, o = terms.index[key]
            lo.append(s)
            hi.append(e)
            off.append(o)
            which.append(np.full(len(s), t))
        cat = (lambda parts: np.concatenate(parts).astype(np.int64)) if keys else (lambda parts: np.zeros(0, np.int64))
        blk_lo, blk_hi, blk_off, blk_term = cat(lo), cat(hi), cat(off), cat(which)
        order = np.argsort(blk_lo, kind="stable")
        blk_lo, blk_hi, blk_off, blk_term = blk_lo[order], blk_hi[order], blk_off[order], blk_term[order]

        code = np.zeros(fn.n, dtype=np.int16)
        for s, e in zip(blk_lo.tolist(), blk_hi.tolist()):
            code[s:e] = _MORPH
        moved_ring = np.zeros(fn.n, dtype=bool)
        for name in morphs + custom:
            moved_ring[terms.ring[name]] = True
        band_joints = []
        for j in joints:
            joint = fn.joints[j]
            code[joint.rigid] = _RIGID + j
            if joint.terms is not None:
                code[joint.band] = _BAND + j
                coupled = joint.band[moved_ring[joint.band]]
                code[coupled] = _EXACT
                band_joints.append(j)
            else:
                code[joint.band] = _EXACT
        for i, j in enumerate(joints):
            for k in joints[i + 1:]:
                code[fn.joints[j].touching & fn.joints[k].touching] = _EXACT
        for name in custom:
            code[terms.ring[name]] = _EXACT
        cut = np.flatnonzero(np.diff(code)) + 1
        run_lo = np.concatenate([[0], cut]).astype(np.int64)
        run_hi = np.concatenate([cut, [fn.n]]).astype(np.int64)
        run_code = code[run_lo].astype(np.int64)
        run_off = np.zeros(len(run_lo), dtype=np.int64)
        for k in np.flatnonzero(run_code >= _BAND):
            joint = fn.joints[int(run_code[k]) - _BAND]
            run_off[k] = fn._jterm_offset[joint.index] + np.searchsorted(joint.band, run_lo[k])
        # exact rows: the faces around them, each with its corners' places among them
        exact_runs = np.flatnonzero(run_code == _EXACT)
        slot = np.full(fn.n, -1, dtype=np.int64)
        if exact_runs.size:
            rows = np.concatenate([np.arange(run_lo[k], run_hi[k]) for k in exact_runs])
            run_off[exact_runs] = np.concatenate([[0], np.cumsum(run_hi[exact_runs] - run_lo[exact_runs])[:-1]])
            slot[rows] = np.arange(len(rows))
        near = slot[fn.faces]
        ex = np.flatnonzero((near >= 0).any(axis=1))
        ex = ex[np.argsort(np.where(near[ex] >= 0, near[ex], fn.n).min(axis=1), kind="stable")]
        ex_faces, ex_slots = fn.faces[ex].astype(np.int32), near[ex].astype(np.int32)
        ex_acc = np.zeros(3 * int((slot >= 0).sum()))
        # the blocks that meet each run of summed rows (morph or rigid), as CSR
        summed = (run_code != _REST) & (run_code != _EXACT) & (run_code < _BAND)
        meets = summed[:, None] & (blk_lo[None, :] < run_hi[:, None]) & (blk_hi[None, :] > run_lo[:, None])
        run_bptr = np.zeros(len(run_lo) + 1, dtype=np.int64)
        np.cumsum(meets.sum(axis=1), out=run_bptr[1:])
        run_blk = np.nonzero(meets)[1].astype(np.int64)
        return _Plan(morphs=morphs, run_lo=run_lo, run_hi=run_hi, run_code=run_code, run_off=run_off,
                     run_bptr=run_bptr, run_blk=run_blk,
                     blk_lo=blk_lo, blk_hi=blk_hi, blk_off=blk_off, blk_term=blk_term,
                     term_i=np.asarray(ti, dtype=np.int64), term_j=np.asarray(tj, dtype=np.int64),
                     band_joints=np.asarray(band_joints, dtype=np.int64), ex_faces=ex_faces, ex_slots=ex_slots, ex_acc=ex_acc,
                     counts={kind: int((run_hi - run_lo)[_kind(run_code) == kind].sum())
                             for kind in ("rest", "morph", "rigid", "band", "exact")})


def _kind(code: np.ndarray) -> np.ndarray:
    return np.select([code == _REST, code == _MORPH, code == _EXACT, code >= _BAND],
                     ["rest", "morph", "exact", "band"], "rigid")
