"""The look of a rig in glTF: one primitive per material, glTF materials from
``shiwa.materials.Material`` (base colour, colour and normal textures embedded in the GLB,
alphaMode BLEND for transparent shells).

Triangles without a material (or a rig without a surface) get the material ``skin``: white
over the vertex colours COLOR_0 when the file has them, else the skin colour. A material the
mesh names but no library defines gets the same look under its own name, a shell blended at
its alpha (``materials.SHELL_ALPHA``).
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from ..errors import ExportError
from ..materials import Material, Surface

__all__ = ["SKIN_FACTOR", "primitive_groups", "gltf_material"]

#: baseColorFactor of the default skin material without vertex colours (linear RGBA).
SKIN_FACTOR = (0.80, 0.62, 0.52, 1.0)
_PBR = {"metallicFactor": 0.0, "roughnessFactor": 0.6}


def primitive_groups(surface: Surface | None, n_faces: int) -> list[tuple[int, np.ndarray]]:
    """(material index or -1, face rows) per primitive (``Surface.material_groups``)."""
    if surface is None:
        return [(-1, np.arange(n_faces))]
    return surface.material_groups()


def _image_bytes(path: Path) -> tuple[bytes, str]:
    """A texture file as PNG or JPEG bytes (other formats are converted to PNG)."""
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise ExportError(f"expected a readable texture file, got {str(path)!r}: {exc}") from None
    if data[:8] == b"\x89PNG\r\n\x1a\n":
        return data, "image/png"
    if data[:3] == b"\xff\xd8\xff":
        return data, "image/jpeg"
    from PIL import Image

    try:
        with Image.open(io.BytesIO(data)) as img:
            out = io.BytesIO()
            img.convert("RGBA" if "A" in img.getbands() else "RGB").save(out, format="PNG")
    except Exception as exc:  # Pillow raises several kinds
        raise ExportError(f"expected a texture image Pillow can read, got {str(path)!r}: {exc}") from None
    return out.getvalue(), "image/png"


class TextureTable:
    """The document's images, textures and one sampler, each texture file embedded once."""

    def __init__(self, buf) -> None:
        self.buf = buf
        self.images: list[dict] = []
        self.textures: list[dict] = []
        self.by_path: dict[Path, int] = {}

    def texture(self, path: Path) -> int:
        if path not in self.by_path:
            data, mime = _image_bytes(path)
            view = self.buf.view(np.frombuffer(data, dtype=np.uint8), mode=None)  # images stay as they are
            self.images.append({"bufferView": view, "mimeType": mime, "name": Path(path).stem})
            self.textures.append({"sampler": 0, "source": len(self.images) - 1})
            self.by_path[path] = len(self.textures) - 1
        return self.by_path[path]

    def image(self, data: bytes, name: str, *, mime: str = "image/png") -> int:
        """A texture of image bytes made here (a baked map), embedded once under ``name``."""
        view = self.buf.view(np.frombuffer(data, dtype=np.uint8), mode=None)
        self.images.append({"bufferView": view, "mimeType": mime, "name": name})
        self.textures.append({"sampler": 0, "source": len(self.images) - 1, "name": name})
        return len(self.textures) - 1

    def write_into(self, doc: dict) -> None:
        if self.textures:
            doc["images"] = self.images
            doc["textures"] = self.textures
            # LINEAR_MIPMAP_LINEAR / LINEAR, repeat (UVs of a wrapped seam may pass 1)
            doc["samplers"] = [{"magFilter": 9729, "minFilter": 9987, "wrapS": 10497, "wrapT": 10497}]


def gltf_material(material: Material | None, *, vertex_colors: bool, textures: TextureTable | None,
                  albedo: int | None = None) -> dict:
    """The glTF material of one primitive. ``textures`` is None when the file has no
    TEXCOORD_0 (a texture cannot be placed without UVs). ``albedo``: the texture of the
    rig's baked albedo (``rig.albedo_texture``), the base colour of the default look."""
    if material is None:
        factor = [1.0, 1.0, 1.0, 1.0] if vertex_colors or albedo is not None else list(SKIN_FACTOR)
        pbr = {"baseColorFactor": factor, **_PBR}
        if albedo is not None:
            pbr["baseColorTexture"] = {"index": albedo}
        return {"name": "skin", "pbrMetallicRoughness": pbr}
    if material.defined:
        factor = list(material.base_color)
    else:
        rgb = [1.0, 1.0, 1.0] if vertex_colors else list(SKIN_FACTOR[:3])
        factor = rgb + [material.base_color[3]]
    pbr: dict = {"baseColorFactor": factor, **_PBR}
    out: dict = {"name": material.name, "pbrMetallicRoughness": pbr}
    if textures is not None and material.texture is not None:
        pbr["baseColorTexture"] = {"index": textures.texture(material.texture)}
    if textures is not None and material.normal_texture is not None:
        out["normalTexture"] = {"index": textures.texture(material.normal_texture)}
    if material.blended:
        out["alphaMode"] = "BLEND"
    extras = {} if material.defined else {"look": "default"}
    if material.role is not None:
        extras["role"] = material.role
    if extras:
        out["extras"] = extras
    return out
