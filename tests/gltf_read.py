"""Reading a .glb's accessors as the glTF spec defines them (with KHR_mesh_quantization:
normalised integers de-normalised, byteStride honoured, sparse values applied), for the tests."""

from __future__ import annotations

import numpy as np

_DTYPE = {5126: np.float32, 5125: np.uint32, 5123: np.uint16, 5122: np.int16, 5121: np.uint8, 5120: np.int8}
_NCOMP = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}


def _denormalise(a: np.ndarray, ctype: int) -> np.ndarray:
    if ctype == 5121:
        return a / 255.0
    if ctype == 5123:
        return a / 65535.0
    if ctype == 5120:
        return np.maximum(a / 127.0, -1.0)
    if ctype == 5122:
        return np.maximum(a / 32767.0, -1.0)
    return a


def _rows(gltf, blob: bytes, view_index: int, dtype, count: int, n: int, offset: int = 0) -> np.ndarray:
    view = gltf.bufferViews[view_index]
    start = (view.byteOffset or 0) + offset
    size = np.dtype(dtype).itemsize * n
    stride = view.byteStride or size
    raw = np.frombuffer(blob, np.uint8, stride * (count - 1) + size if count else 0, start)
    if count == 0:
        return np.zeros((0, n), dtype)
    rows = np.lib.stride_tricks.as_strided(raw, (count, size), (stride, 1))
    return np.ascontiguousarray(rows).view(dtype).reshape(count, n)


def read_accessor(gltf, blob: bytes, index: int) -> np.ndarray:
    """(count, n) float64 (or integer, for integer accessors that are not normalised)."""
    a = gltf.accessors[index]
    n = _NCOMP[a.type]
    dtype = _DTYPE[a.componentType]
    if a.bufferView is None:
        out = np.zeros((a.count, n), dtype)
    else:
        out = _rows(gltf, blob, a.bufferView, dtype, a.count, n, a.byteOffset or 0).copy()
    if a.sparse is not None:
        sp = a.sparse
        idx = _rows(gltf, blob, sp.indices.bufferView, _DTYPE[sp.indices.componentType], sp.count, 1)[:, 0]
        out[idx] = _rows(gltf, blob, sp.values.bufferView, dtype, sp.count, n)
    if a.normalized:
        return _denormalise(out.astype(np.float64), a.componentType)
    return out.astype(np.float64) if dtype == np.float32 else out
