"""The binary chunk of a .glb being assembled: bufferViews and accessors as plain glTF dicts,
quantised where ``KHR_mesh_quantization`` allows it, and optionally compressed with
``EXT_meshopt_compression`` (meshoptimizer's codec, from the ``meshopt`` package).

Quantised forms (the glTF 2.0 accessor rules with ``KHR_mesh_quantization``):

- unit vectors (NORMAL) as normalised signed bytes, VEC3 in a 4-byte stride: at most
  ``0.5 / 127`` off per component, about 0.4 degrees;
- skin weights as normalised unsigned shorts, each row summing to exactly 65535;
- colours as normalised unsigned bytes (VEC3, 4-byte stride), texture coordinates in [0, 1]
  as normalised unsigned shorts;
- morph NORMAL deltas as normalised signed bytes where every component of the target is
  within [-1, 1] (else float32);
- POSITION and morph POSITION deltas as float32 metres, or (``positions="int16"``) as
  normalised shorts on the grid of ``gltf_quantize`` (a 10 um step, 5 um rounding), the grid
  undone by the inverse bind matrices (or the node transform of an unskinned mesh).
  Compressed, float32 positions and deltas go through meshopt's EXPONENTIAL filter (bits from
  ``EXP_ERROR_M``): still float32 to the player, within 5 um per component.
"""

from __future__ import annotations

import numpy as np

from ..errors import ExportError
from .gltf_quantize import PositionGrid

#: m: the most a compressed file's positions and morph deltas may move per component under
#: meshopt's EXPONENTIAL filter (relative error <= 2^-(bits-1) per component: the bits are
#: the fewest that keep the view's largest value within this).
EXP_ERROR_M = 5e-6

#: a compressed float32 morph NORMAL delta's error per component: half a normalised byte's step
NORMAL_EXP_ERROR = 0.5 / 127.0

__all__ = ["GltfBuffer", "cache_order", "EXP_ERROR_M", "num", "FLOAT", "UINT", "USHORT", "UBYTE", "BYTE", "SHORT",
           "ARRAY_BUFFER", "ELEMENT_ARRAY_BUFFER", "MESHOPT", "QUANTIZATION"]

FLOAT, UINT, USHORT, SHORT, UBYTE, BYTE = 5126, 5125, 5123, 5122, 5121, 5120
ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER = 34962, 34963
MESHOPT = "EXT_meshopt_compression"
QUANTIZATION = "KHR_mesh_quantization"
_CTYPE = {np.float32: FLOAT, np.uint32: UINT, np.uint16: USHORT, np.int16: SHORT, np.uint8: UBYTE, np.int8: BYTE}
_NCOMP = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}


def num(x) -> float | int:
    """A numpy scalar as a JSON number."""
    x = x.item() if hasattr(x, "item") else x
    return x if isinstance(x, int) else float(x)


def _exp_bits(values: np.ndarray, error: float = EXP_ERROR_M) -> int:
    """Mantissa bits for the EXPONENTIAL filter keeping ``values`` within ``error``."""
    top = float(np.abs(values).max()) if values.size else 0.0
    if top <= error:
        return 2
    return int(min(24, max(2, np.ceil(np.log2(top / error)) + 1)))


def _fits_bytes(normals: np.ndarray) -> bool:
    """Morph NORMAL deltas fit normalised bytes: every component within [-1, 1]."""
    return normals.size == 0 or float(np.abs(normals).max()) <= 1.0


def _normal_bytes(normals: np.ndarray) -> np.ndarray:
    return np.clip(np.round(normals * 127.0), -127, 127).astype(np.int8)


def _padded(data: np.ndarray, stride: int) -> np.ndarray:
    """(n, k) elements as (n, stride) bytes rows, zero-padded (glTF aligns vertex attributes to 4 bytes)."""
    rows = np.ascontiguousarray(data).reshape(data.shape[0], -1)
    raw = rows.view(np.uint8).reshape(rows.shape[0], -1)
    if raw.shape[1] == stride:
        return raw
    out = np.zeros((raw.shape[0], stride), dtype=np.uint8)
    out[:, : raw.shape[1]] = raw
    return out


def cache_order(faces: np.ndarray) -> np.ndarray:
    """The triangles ``faces (F, 3)`` in the order a GPU's vertex cache likes (meshoptimizer's),
    each with its own corners and winding, the vertex numbering untouched: meshopt's
    TRIANGLES codec then finds most edges in its FIFO (half the encoded size of the mesh's
    own order on the built-in head)."""
    meshopt = _meshopt()
    faces = np.asarray(faces)
    if faces.size == 0:
        return faces
    new, remap, _ = meshopt.reorder_mesh(faces.astype(np.uint32).ravel(), True, False)
    remap = np.asarray(remap, dtype=np.int64)
    used = np.flatnonzero(remap != 0xFFFFFFFF)
    back = np.empty(int(remap[used].max()) + 1, dtype=np.int64)
    back[remap[used]] = used
    return back[np.asarray(new, dtype=np.int64)].reshape(-1, 3).astype(faces.dtype)


def _meshopt():
    try:
        import meshopt
    except ImportError:
        raise ExportError("expected the meshopt package for --compress (pip install 'shiwa[compress]'), "
                          "got none installed") from None
    return meshopt


class GltfBuffer:
    """The views (with what the meshopt encoder needs to know of each) and the accessors."""

    def __init__(self) -> None:
        self.chunks: list[bytes] = []
        self.size = 0
        self.views: list[dict] = []
        self.accessors: list[dict] = []
        self.codec: list[tuple[str, int, int] | None] = []  # per view: (mode, element size, exp bits) or None (as is)
        self.quantized = False

    # -- views ----------------------------------------------------------------------------
    def view(self, data: np.ndarray, *, target: int | None = None, stride: int | None = None,
             mode: str | None = "ATTRIBUTES", exp_bits: int = 0) -> int:
        """A bufferView of ``data``'s rows; ``stride`` pads each row (a vertex attribute's
        byteStride); ``mode`` is the meshopt mode (None: never compressed, e.g. images);
        ``exp_bits`` > 0 marks float32 VEC3 rows for meshopt's EXPONENTIAL filter with that
        many mantissa bits, each component its own exponent (compressed files only)."""
        data = np.ascontiguousarray(data)
        rows = _padded(data.reshape(data.shape[0] if data.ndim else 1, -1), stride) if stride else None
        raw = (rows if rows is not None else data).tobytes()
        pad = -self.size % 4
        if pad:
            self.chunks.append(b"\0" * pad)
            self.size += pad
        view = {"buffer": 0, "byteOffset": self.size, "byteLength": len(raw)}
        if target is not None:
            view["target"] = target
        if stride and target == ARRAY_BUFFER:
            view["byteStride"] = stride
        self.chunks.append(raw)
        self.size += len(raw)
        self.views.append(view)
        if mode is None or not raw:
            self.codec.append(None)
        else:
            element = stride or (data.nbytes // max(data.shape[0], 1) if data.ndim else data.nbytes)
            self.codec.append((mode, element, exp_bits))
        return len(self.views) - 1

    # -- accessors ------------------------------------------------------------------------
    def accessor(self, data: np.ndarray, kind: str, *, target: int | None = None, bounds: bool = False,
                 name: str | None = None, normalized: bool = False, stride: int | None = None) -> int:
        ctype = _CTYPE[data.dtype.type]
        if ctype != FLOAT and target == ARRAY_BUFFER and (normalized or ctype in (SHORT, BYTE)):
            self.quantized = True
        mode = "INDICES" if target == ELEMENT_ARRAY_BUFFER else "ATTRIBUTES"
        if mode == "INDICES" and data.size % 3 == 0:
            mode = "TRIANGLES"
        exp_bits = _exp_bits(data) if kind == "VEC3" and ctype == FLOAT and target == ARRAY_BUFFER else 0
        acc = {"bufferView": self.view(data, target=target, stride=stride, mode=mode, exp_bits=exp_bits), "componentType": ctype,
               "count": int(data.shape[0]) if data.ndim > 1 else int(data.size // _NCOMP[kind]), "type": kind}
        if normalized:
            acc["normalized"] = True
        if bounds:
            flat = data.reshape(acc["count"], -1)
            acc["min"] = [num(x) for x in flat.min(axis=0)]
            acc["max"] = [num(x) for x in flat.max(axis=0)]
        if name:
            acc["name"] = name
        self.accessors.append(acc)
        return len(self.accessors) - 1

    def unit_vectors(self, n: np.ndarray, *, target: int | None = ARRAY_BUFFER) -> int:
        """VEC3 unit vectors as normalised bytes, 4-byte stride (rounding per component)."""
        q = np.clip(np.round(np.asarray(n, dtype=np.float64) * 127.0), -127, 127).astype(np.int8)
        return self.accessor(q, "VEC3", target=target, normalized=True, stride=4)

    def skin(self, joints: np.ndarray, w: np.ndarray) -> tuple[int, int]:
        """(JOINTS_0, WEIGHTS_0): VEC4 weights summing to 1 as normalised ushorts, each row's
        sum exactly 65535; a slot whose weight rounds to 0 moves to joint 0."""
        w = np.asarray(w, dtype=np.float64)
        q = np.floor(w * 65535.0 + 0.5).astype(np.int64)
        q[np.arange(len(q)), np.argmax(w, axis=1)] += 65535 - q.sum(axis=1)
        if q.min() < 0 or q.max() > 65535:
            raise ExportError("expected skin weights in [0, 1] summing to 1 per vertex")
        joints = np.where(q > 0, joints, 0).astype(joints.dtype)
        return (self.accessor(joints, "VEC4", target=ARRAY_BUFFER),
                self.accessor(q.astype(np.uint16), "VEC4", target=ARRAY_BUFFER, normalized=True))

    def colors(self, c: np.ndarray) -> int:
        """VEC3 linear colours in [0, 1] as normalised ubytes (4-byte stride)."""
        q = np.clip(np.round(np.asarray(c, dtype=np.float64) * 255.0), 0, 255).astype(np.uint8)
        return self.accessor(q, "VEC3", target=ARRAY_BUFFER, normalized=True, stride=4)

    def texcoords(self, uv: np.ndarray) -> int:
        """VEC2 texture coordinates: normalised ushorts when all lie in [0, 1] (a step of
        1/65535, under a texel of any texture up to 32k), else float32."""
        uv = np.asarray(uv, dtype=np.float64)
        if uv.size and (uv.min() < 0.0 or uv.max() > 1.0):
            return self.accessor(uv.astype(np.float32), "VEC2", target=ARRAY_BUFFER)
        q = np.round(uv * 65535.0).astype(np.uint16)
        return self.accessor(q, "VEC2", target=ARRAY_BUFFER, normalized=True)

    def sparse_target(self, count: int, indices: np.ndarray, positions: np.ndarray, normals: np.ndarray | None,
                      *, name: str, grid: PositionGrid | None = None) -> dict[str, int]:
        """A morph target's sparse accessors over ``count`` vertices, zero except at sorted
        unique ``indices``: POSITION (float32 VEC3, or with a ``grid`` normalised shorts, with
        min/max as glTF requires) and, when given, NORMAL deltas (normalised bytes where they
        fit [-1, 1], else float32); both read the same indices bufferView. Quantised, a row
        whose every stored value rounds to 0 is left out (the player reads 0 there anyway)."""
        normals = None if normals is None else np.asarray(normals, dtype=np.float64).reshape(-1, 3)
        if grid is not None:
            positions = grid.deltas(np.asarray(positions, dtype=np.float64).reshape(-1, 3))
            keep = np.any(positions != 0, axis=1)
            if normals is not None:
                keep |= np.any(_normal_bytes(normals) != 0, axis=1) if _fits_bytes(normals) else np.any(normals != 0, axis=1)
            indices, positions = np.asarray(indices)[keep], positions[keep]
            normals = None if normals is None else normals[keep]
            self.quantized = True
        else:
            positions = np.asarray(positions, dtype=np.float32).reshape(-1, 3)
        out: dict[str, int] = {}
        index_view = None
        if indices.size:
            itype = np.uint16 if count <= 0xFFFF else np.uint32
            index_view = self.view(indices.astype(itype))
        cols = {"POSITION": positions}
        if normals is not None:
            cols["NORMAL"] = normals
        for attr, values in cols.items():
            acc: dict = {"componentType": FLOAT, "count": int(count), "type": "VEC3", "name": f"{name}.{attr.lower()}"}
            if attr == "NORMAL" and _fits_bytes(values):
                acc["componentType"], acc["normalized"] = BYTE, True
                values = _normal_bytes(values)
                self.quantized = True
            elif values.dtype == np.int16:
                acc["componentType"], acc["normalized"] = SHORT, True
            else:
                values = values.astype(np.float32)
            # compressed float32 deltas: positions within EXP_ERROR_M, normals within the
            # normalised bytes' half step
            error = NORMAL_EXP_ERROR if attr == "NORMAL" else EXP_ERROR_M
            if attr == "POSITION" and not np.any(values):
                pass  # e.g. a NORMAL-only corrective: no data, all zeros (glTF's accessor without a view)
            elif index_view is not None:
                acc["sparse"] = {
                    "count": int(indices.size),
                    "indices": {"bufferView": index_view,
                                "componentType": USHORT if count <= 0xFFFF else UINT},
                    "values": {"bufferView": self.view(values, exp_bits=_exp_bits(values, error) if values.dtype == np.float32 else 0)},
                }
            if attr == "POSITION":
                lo = values.min(axis=0) if values.size else np.zeros(3, values.dtype)
                hi = values.max(axis=0) if values.size else np.zeros(3, values.dtype)
                if indices.size < count:
                    lo, hi = np.minimum(lo, 0.0), np.maximum(hi, 0.0)
                acc["min"] = [num(x) for x in lo]
                acc["max"] = [num(x) for x in hi]
            self.accessors.append(acc)
            out[attr] = len(self.accessors) - 1
        return out

    def positions(self, rest: np.ndarray, grid: PositionGrid | None) -> int:
        """POSITION: float32 metres, or on ``grid`` normalised shorts (8-byte stride); min/max
        as stored (integers for the shorts, as glTF defines bounds of normalised accessors)."""
        if grid is None:
            return self.accessor(np.asarray(rest, dtype=np.float32), "VEC3", target=ARRAY_BUFFER, bounds=True)
        return self.accessor(grid.positions(rest), "VEC3", target=ARRAY_BUFFER, bounds=True, normalized=True, stride=8)

    # -- the chunk ------------------------------------------------------------------------
    def blob(self) -> bytes:
        pad = -self.size % 4
        return b"".join(self.chunks) + b"\0" * pad

    def compressed(self) -> tuple[bytes, list[dict], list[dict]]:
        """(BIN chunk, bufferViews, buffers) with every compressible view encoded by
        meshoptimizer (``EXT_meshopt_compression``): the views keep their offsets in a
        fallback buffer without data (buffer 1, ``fallback: true``) and read their encoded
        bytes from buffer 0; views kept as they are (images) move into buffer 0."""
        meshopt = _meshopt()
        raw = self.blob()
        chunks, size, views = [], 0, []
        for view, codec in zip(self.views, self.codec):
            data = raw[view["byteOffset"]: view["byteOffset"] + view["byteLength"]]
            pad = -size % 4
            chunks.append(b"\0" * pad)
            size += pad
            if codec is None:
                chunks.append(data)
                views.append({**view, "byteOffset": size})
                size += len(data)
                continue
            mode, element, exp_bits = codec
            filt = None
            if exp_bits:
                floats = np.frombuffer(data, dtype=np.float32).reshape(-1, 3)
                data = meshopt.encode_filter_exp(floats, exp_bits, "Separate").tobytes()
                filt, element = "EXPONENTIAL", 12
            if mode == "ATTRIBUTES" and (element % 4 or element > 256 or len(data) % element):
                # meshopt strides are multiples of 4: group elements so that each byte lane
                # still holds one component (3-byte rows -> 12-byte groups of four)
                element = int(np.lcm(element, 4)) if element <= 64 else 4
                data = data + b"\0" * (-len(data) % element)
            arr = np.frombuffer(data, dtype=np.uint8)
            if mode == "ATTRIBUTES":
                encoded = meshopt.encode_gltf_buffer(arr.reshape(-1, element), mode)
                count = len(data) // element
            else:
                element = 2 if len(data) and self._index_width(view) == 2 else 4
                idx = np.frombuffer(data, dtype=np.uint16 if element == 2 else np.uint32)
                encoded = meshopt.encode_gltf_buffer(idx.astype(np.uint32), mode)
                count = len(idx)
            chunks.append(encoded)
            ext = {"buffer": 0, "byteOffset": size, "byteLength": len(encoded), "byteStride": element,
                   "count": count, "mode": mode}
            if filt:
                ext["filter"] = filt
            size += len(encoded)
            out = {**view, "buffer": 1, "extensions": {MESHOPT: ext}}
            if out["byteLength"] < count * element:  # the padding the decoder writes
                out["byteLength"] = count * element
            views.append(out)
        chunks.append(b"\0" * (-size % 4))
        size += -size % 4
        fallback = max((v["byteOffset"] + v["byteLength"] for v in views if v["buffer"] == 1), default=0)
        buffers = [{"byteLength": size}, {"byteLength": max(fallback, 4), "extensions": {MESHOPT: {"fallback": True}}}]
        return b"".join(chunks), views, buffers

    def _index_width(self, view: dict) -> int:
        i = self.views.index(view)
        for acc in self.accessors:
            if acc.get("bufferView") == i:
                return 2 if acc["componentType"] == USHORT else 4
        return 4
