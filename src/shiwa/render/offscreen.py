"""Offscreen rendering of a face mesh to an image: moderngl on EGL (Mesa llvmpipe on a
machine without a GPU), with a matplotlib fallback (``fallback.py``) when EGL is missing.

The material is a simple skin: warm albedo, wrapped Lambert diffuse (a cheap stand-in for
subsurface scattering, wider in red than in blue), a faint Blinn-Phong sheen, and a hemisphere
ambient. Shading uses per-pixel normals interpolated from the vertex normals, so geometric
wrinkles read even where the mesh is only a little finer than they are.

The lights are placed in the *camera's* frame, so every view is lit alike. The key light comes
from above the camera, a little to its left, about 64 degrees above the horizontal: it reaches
the forehead (whose normal tilts up by 15-30 degrees) 40-55 degrees off its normal, where the
diffuse term is still bright yet changes quickly with the normal. A 1 mm furrow 10 mm wide tilts its walls by
about +-15 degrees, enough to change their brightness by a large fraction, so horizontal
forehead lines show plainly (vertical lines less so: the key's sideways component is smaller).
A weak fill from the lower right keeps the shadow side readable and a rim light from behind
separates the silhouette from the background.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..atomic import atomic_path
from ..errors import MeshError, ShiwaError
from ..mesh import check_faces, check_normals, check_vertices, vertex_normals
from .camera import VIEWS, Camera, frame_mesh

__all__ = ["Light", "Lighting", "Material", "DEFAULT_LIGHTING", "SKIN", "render", "save_png", "check_image", "check_colors"]

#: Environment variable that forces a backend: "egl" or "matplotlib".
BACKEND_ENV = "SHIWA_RENDER_BACKEND"
DEFAULT_BACKGROUND = (0.20, 0.21, 0.23)
MAX_SIZE = 8192


@dataclass(frozen=True)
class Light:
    """A directional light. ``direction`` points *toward* the light, in the camera frame
    (x right, y up, z toward the viewer); ``color`` is linear RGB radiance."""

    direction: tuple[float, float, float]
    color: tuple[float, float, float]


@dataclass(frozen=True)
class Lighting:
    """Three directional lights (key, fill, rim) and a sky/ground hemisphere ambient."""

    key: Light = Light((-0.25, 0.90, 0.35), (1.85, 1.75, 1.62))
    fill: Light = Light((0.75, -0.15, 0.65), (0.42, 0.44, 0.50))
    rim: Light = Light((0.30, 0.45, -0.85), (0.65, 0.65, 0.70))
    sky: tuple[float, float, float] = (0.20, 0.21, 0.24)
    ground: tuple[float, float, float] = (0.10, 0.08, 0.07)

    @property
    def lights(self) -> tuple[Light, Light, Light]:
        return (self.key, self.fill, self.rim)


@dataclass(frozen=True)
class Material:
    """Skin-like material. ``albedo`` linear RGB; ``wrap`` per channel: how far light wraps
    past the terminator (0 = plain Lambert); ``specular`` strength and ``shininess``."""

    albedo: tuple[float, float, float] = (0.60, 0.36, 0.25)
    wrap: tuple[float, float, float] = (0.22, 0.10, 0.06)
    specular: float = 0.07
    shininess: float = 28.0


DEFAULT_LIGHTING = Lighting()
SKIN = Material()


def check_image(image) -> np.ndarray:
    """An ``(H, W, 3)`` (or ``(H, W, 4)``) uint8 image, or a ``ShiwaError`` saying what came."""
    a = np.asarray(image)
    if a.ndim != 3 or a.shape[2] not in (3, 4) or a.shape[0] < 1 or a.shape[1] < 1:
        raise ShiwaError(f"expected an (H, W, 3) image, got shape {a.shape}")
    if a.dtype != np.uint8:
        raise ShiwaError(f"expected a uint8 image, got dtype {a.dtype}")
    return a


def check_size(size) -> tuple[int, int]:
    """``(width, height)`` positive ints up to MAX_SIZE."""
    try:
        w, h = size
        w_i, h_i = int(w), int(h)
    except (TypeError, ValueError):
        raise ShiwaError(f"expected size as (width, height), got {size!r}") from None
    if w_i != w or h_i != h or not (1 <= w_i <= MAX_SIZE and 1 <= h_i <= MAX_SIZE):
        raise ShiwaError(f"expected size (width, height) as integers in [1, {MAX_SIZE}], got {size!r}")
    return w_i, h_i


def _check_color(color, name: str) -> np.ndarray:
    c = np.asarray(color, dtype=np.float64)
    if c.shape != (3,) or not np.isfinite(c).all() or c.min() < 0 or c.max() > 1:
        raise ShiwaError(f"expected {name} as 3 floats in [0, 1], got {color!r}")
    return c


def check_colors(colors, n_vertices: int) -> np.ndarray:
    """``(V, 3)`` per-vertex albedo in [0, 1], or a ``MeshError`` saying what came."""
    c = np.asarray(colors, dtype=np.float64)
    if c.shape != (n_vertices, 3):
        raise MeshError(f"expected colors of shape {(n_vertices, 3)} (one RGB per vertex), got {c.shape}")
    if not np.isfinite(c).all() or c.min() < 0.0 or c.max() > 1.0:
        raise MeshError("expected colors as finite values in [0, 1]")
    return c


def check_texture(texture) -> np.ndarray:
    """An albedo texture as ``(S, S, 4)`` float32 RGBA in [0, 1] (alpha 1 where it has none)."""
    t = np.asarray(texture, dtype=np.float32)
    if t.ndim != 3 or t.shape[2] not in (3, 4) or t.shape[0] < 1 or t.shape[1] < 1:
        raise ShiwaError(f"expected an albedo texture of shape (H, W, 3) or (H, W, 4), got {t.shape}")
    if not np.isfinite(t).all() or t.min() < 0.0 or t.max() > 1.0:
        raise ShiwaError("expected an albedo texture of finite linear values in [0, 1], got values outside")
    if t.shape[2] == 3:
        t = np.concatenate([t, np.ones(t.shape[:2] + (1,), dtype=np.float32)], axis=2)
    return np.ascontiguousarray(t)


def prepare(vertices, faces, normals=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Validate a mesh for rendering; compute unit vertex normals when not given."""
    v = check_vertices(vertices)
    f = check_faces(faces, v.shape[0])
    if normals is None:
        n = vertex_normals(v, f)
    else:
        n = check_normals(normals, v.shape[0])
        length = np.linalg.norm(n, axis=1)
        if (length == 0).any():  # a zero normal would shade as NaN: use the mesh's own there
            n = n.copy()
            n[length == 0] = vertex_normals(v, f)[length == 0]
    return v, f, n


def world_lights(camera: Camera, lighting: Lighting) -> list[tuple[np.ndarray, np.ndarray]]:
    """The lights' unit directions (toward the light) in world coordinates, with colours."""
    right, up, back = camera.basis
    out = []
    for light in lighting.lights:
        d = np.asarray(light.direction, dtype=np.float64)
        d = d[0] * right + d[1] * up + d[2] * back
        out.append((d / np.linalg.norm(d), np.asarray(light.color, dtype=np.float64)))
    return out


def render(
    vertices,
    faces,
    normals=None,
    *,
    view: str = "front",
    size: tuple[int, int] = (768, 768),
    background=DEFAULT_BACKGROUND,
    camera: Camera | None = None,
    light: Lighting | None = None,
    material: Material | None = None,
    colors=None,
    samples: int = 4,
    cull_back: bool = False,
    backend: str | None = None,
    surface=None,
    detail=None,
    texture=None,
) -> np.ndarray:
    """Render a triangle mesh to an ``(H, W, 3) uint8`` sRGB image.

    vertices : (V, 3) metres (glTF frame); faces : (F, 3) int, counter-clockwise from outside;
    normals : (V, 3) vertex normals (computed with ``shiwa.mesh.vertex_normals`` when None).
    view : "front", "three-quarter" or "side" (see ``camera.py``), used when ``camera`` is None
    to frame the mesh's bounding box. size : (width, height) pixels. background : RGB in [0, 1].
    light : a ``Lighting`` (default ``DEFAULT_LIGHTING``); material : a ``Material`` (``SKIN``).
    colors : optional (V, 3) per-vertex albedo, linear RGB in [0, 1], in place of the
    material's (e.g. eyes and lips: ``render.cli.rig_albedo``).
    samples : MSAA samples per pixel (clipped to what the context offers).
    cull_back : skip triangles seen from behind (clockwise on screen). About a third faster
    on llvmpipe; only for meshes wound counter-clockwise seen from outside (a rig's are: its
    builder refuses a face looking the wrong way). Off by default: with it a mesh wound the
    other way renders inside out. The matplotlib fallback ignores it.
    backend : "egl" or "matplotlib"; default from the environment variable
    ``SHIWA_RENDER_BACKEND``, else EGL with a warned fallback to matplotlib.
    surface : optional ``shiwa.materials.Surface`` over ``faces`` (a rig's ``rig.surface``):
    its corner UVs, materials and textures are drawn (``render.surface``), blended materials
    (transparent shells) over the opaque ones, without writing depth. The matplotlib fallback
    draws each triangle in its material's colour and the texel at its centre, shells blended
    in its back-to-front order.

    detail : optional ``(S, S, 3)`` unit tangent-space normals over ``surface``'s UVs (rows from
    the image's top; T along +U, B = N x T, as ``rig.wrinkle_maps`` bakes them, e.g. their
    blend ``wrinkle_maps.blend_maps``): each pixel's normal is tilted by the texel's, in the
    tangent frame of the UVs (from screen derivatives). GL only; the matplotlib fallback
    ignores it.

    texture : optional ``(S, S, 3)`` (or ``4``) linear albedo over ``surface``'s UVs (rows
    from the image's top; a rig's baked albedo, ``rig.albedo_texture.rig_albedo_map``), in
    place of per-vertex ``colors`` on the faces whose material no library defines: a colour
    border then runs through the triangles, not along their edges. Not with ``colors``.

    Pass the same ``camera`` for every frame of a video: framing from each frame's own box
    would make the picture breathe.
    """
    if view not in VIEWS:
        raise ShiwaError(f"expected a view among {sorted(VIEWS)}, got {view!r}")
    w, h = check_size(size)
    bg = _check_color(background, "background")
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 1:
        raise ShiwaError(f"expected samples as an integer >= 1, got {samples!r}")
    v, f, n = prepare(vertices, faces, normals)
    cam = camera if camera is not None else frame_mesh(v, view=view, size=(w, h))
    if not isinstance(cam, Camera):
        raise ShiwaError(f"expected a Camera, got {type(cam).__name__}")
    lighting = DEFAULT_LIGHTING if light is None else light
    mat = SKIN if material is None else material
    if not isinstance(lighting, Lighting) or not isinstance(mat, Material):
        raise ShiwaError("expected light as a Lighting and material as a Material")
    if texture is not None:
        if colors is not None:
            raise ShiwaError("expected colors or an albedo texture, got both")
        texture = check_texture(texture)
        if surface is None or surface.uv is None:
            raise ShiwaError("expected a surface with UVs to place the albedo texture on, got none")
        albedo = np.ones(3)
    else:
        albedo = check_colors(colors, v.shape[0]) if colors is not None else np.asarray(mat.albedo, dtype=np.float64)
    from .surface import draw_list

    draw = draw_list(v, f, n, albedo, surface, colors_given=colors is not None, albedo_map=texture)
    if detail is not None:
        detail = np.asarray(detail, dtype=np.float32)
        if detail.ndim != 3 or detail.shape[2] != 3 or detail.shape[0] != detail.shape[1] or not np.isfinite(detail).all():
            raise ShiwaError(f"expected detail normals of shape (S, S, 3), got {detail.shape}")
        if draw.uv is None:
            raise ShiwaError("expected a surface with UVs to place the detail normals on, got none")

    chosen = backend if backend is not None else os.environ.get(BACKEND_ENV, "").strip().lower() or None
    if chosen not in (None, "egl", "matplotlib"):
        raise ShiwaError(f"expected backend 'egl' or 'matplotlib', got {chosen!r}")
    if chosen != "matplotlib":
        try:
            renderer = _gl_renderer()
        except GLUnavailable as exc:
            if chosen == "egl":
                raise
            warnings.warn(
                f"EGL rendering unavailable ({exc}); falling back to matplotlib (slower, flat shading)",
                RuntimeWarning,
                stacklevel=2,
            )
        else:
            return renderer.draw(draw, cam, lighting, mat, bg, (w, h), int(samples), bool(cull_back), detail)
    from .fallback import draw as draw_fallback

    return draw_fallback(draw, cam, lighting, mat, bg, (w, h), cull_back=bool(cull_back))


class GLUnavailable(RuntimeError):
    """No OpenGL context could be made (moderngl missing, no EGL, no Mesa driver)."""


_VERTEX_SHADER = """
#version 330
uniform mat4 mvp;
in vec3 in_position;
in vec3 in_normal;
in vec3 in_albedo;
in vec2 in_uv;
out vec3 v_pos;
out vec3 v_normal;
out vec3 v_albedo;
out vec2 v_uv;
void main() {
    v_pos = in_position;
    v_normal = in_normal;
    v_albedo = in_albedo;
    v_uv = vec2(in_uv.x, 1.0 - in_uv.y);  // OBJ's v runs up from the image's bottom row
    gl_Position = mvp * vec4(in_position, 1.0);
}
"""

_FRAGMENT_SHADER = """
#version 330
in vec3 v_pos;
in vec3 v_normal;
in vec3 v_albedo;
in vec2 v_uv;
uniform sampler2D tex;
uniform float use_tex;
uniform sampler2D detail_tex;
uniform float use_detail;
uniform vec4 base;
uniform float own;
uniform vec3 eye;
uniform vec3 light_dir[3];
uniform vec3 light_color[3];
uniform vec3 sky;
uniform vec3 ground;
uniform vec3 world_up;
uniform vec3 wrap;
uniform float specular;
uniform float shininess;
out vec4 f_color;
void main() {
    vec3 n = normalize(v_normal);
    if (!gl_FrontFacing) n = -n;
    if (use_detail > 0.5) {
        // the texel's tangent-space normal in the UVs' frame: T along dP/dU (from the
        // screen derivatives of the position and the UVs), made perpendicular to n
        vec3 q0 = dFdx(v_pos), q1 = dFdy(v_pos);
        vec2 st0 = dFdx(v_uv), st1 = dFdy(v_uv);
        float det = st0.x * st1.y - st1.x * st0.y;
        vec3 t = (q0 * st1.y - q1 * st0.y) * sign(det);
        t -= n * dot(n, t);
        if (det != 0.0 && dot(t, t) > 0.0) {
            t = normalize(t);
            vec3 m = texture(detail_tex, v_uv).xyz;
            n = normalize(m.x * t + m.y * cross(n, t) + m.z * n);
        }
    }
    vec3 v = normalize(eye - v_pos);
    vec3 irradiance = mix(ground, sky, 0.5 + 0.5 * dot(n, world_up));
    vec3 sheen = vec3(0.0);
    for (int i = 0; i < 3; i++) {
        float ndl = dot(n, light_dir[i]);
        // wrapped Lambert: light bleeds past the terminator, more in red (subsurface)
        irradiance += light_color[i] * clamp((vec3(ndl) + wrap) / (1.0 + wrap), 0.0, 1.0);
        if (ndl > 0.0) {
            vec3 hv = normalize(light_dir[i] + v);
            sheen += light_color[i] * pow(max(dot(n, hv), 0.0), shininess) * ndl;
        }
    }
    vec4 t = mix(vec4(1.0), texture(tex, v_uv), use_tex);
    vec3 albedo = mix(v_albedo, vec3(1.0), own) * base.rgb * t.rgb;
    vec3 c = albedo * irradiance + specular * sheen;
    c = c / (1.0 + 0.12 * c);  // soft shoulder instead of hard clipping
    f_color = vec4(pow(clamp(c, 0.0, 1.0), vec3(1.0 / 2.2)), base.a * t.a);
}
"""


class _GLRenderer:
    """One EGL context, program and set of buffers, reused by every call (video frames)."""

    def __init__(self) -> None:
        try:
            import moderngl
        except ImportError as exc:
            raise GLUnavailable(f"moderngl is not installed ({exc}); install the 'render' extra") from exc
        try:
            self.ctx = moderngl.create_standalone_context(backend="egl")
        except Exception as exc:  # moderngl/glcontext raise plain Exceptions
            raise GLUnavailable(f"could not create an EGL context: {exc}") from exc
        self.prog = self.ctx.program(vertex_shader=_VERTEX_SHADER, fragment_shader=_FRAGMENT_SHADER)
        self.framebuffers: dict[tuple[int, int, int], tuple] = {}
        self.positions = self.normals = self.albedo = self.uv = self.indices = self.vao = None
        self.faces_cached: np.ndarray | None = None
        self.textures: dict = {}  # path -> (mtime, texture)
        self.white = self.ctx.texture((1, 1), 4, np.ones(4, dtype="f4").tobytes(), dtype="f4")

    def _framebuffer(self, size: tuple[int, int], samples: int):
        key = (size[0], size[1], samples)
        if key not in self.framebuffers:
            ctx = self.ctx
            if len(self.framebuffers) > 4:  # sizes change rarely; keep the cache small
                for fbos in self.framebuffers.values():
                    for fb in fbos:
                        fb.release()
                self.framebuffers.clear()
            msaa = ctx.framebuffer(
                color_attachments=[ctx.renderbuffer(size, 4, samples=samples)],
                depth_attachment=ctx.depth_renderbuffer(size, samples=samples),
            )
            resolve = ctx.framebuffer(color_attachments=[ctx.renderbuffer(size, 4)])
            self.framebuffers[key] = (msaa, resolve)
        return self.framebuffers[key]

    def _texture(self, path):
        """The texture of a file, uploaded once (again when the file changes), or of an
        in-memory RGBA image (``check_texture``), uploaded again only for another image."""
        if path is None:
            return self.white
        if isinstance(path, np.ndarray):
            hit = self.textures.get("image")
            if hit is None or hit[0] is not path:
                if hit is not None:
                    hit[1].release()
                t = self.ctx.texture((path.shape[1], path.shape[0]), 4, path.tobytes(), dtype="f4")
                t.build_mipmaps()
                self.textures["image"] = hit = (path, t)
            return hit[1]
        stamp = Path(path).stat().st_mtime_ns
        hit = self.textures.get(path)
        if hit is None or hit[0] != stamp:
            from .surface import load_texture

            if hit is not None:
                hit[1].release()
            rgba = load_texture(path)
            t = self.ctx.texture((rgba.shape[1], rgba.shape[0]), 4, np.ascontiguousarray(rgba).tobytes(), dtype="f4")
            t.build_mipmaps()
            t.repeat_x = t.repeat_y = True
            self.textures[path] = hit = (stamp, t)
        return hit[1]

    def _upload(self, v: np.ndarray, f: np.ndarray, n: np.ndarray, albedo: np.ndarray, uv) -> None:
        ctx = self.ctx
        pos = np.ascontiguousarray(v, dtype="f4")
        nrm = np.ascontiguousarray(n, dtype="f4")
        alb = np.ascontiguousarray(np.broadcast_to(albedo, v.shape), dtype="f4")
        tex = np.ascontiguousarray(np.zeros((len(v), 2)) if uv is None else uv, dtype="f4")
        rebuild = False
        if self.positions is None or self.positions.size != pos.nbytes:
            for buf in (self.positions, self.normals, self.albedo, self.uv):
                if buf is not None:
                    buf.release()
            self.positions = ctx.buffer(reserve=pos.nbytes)
            self.normals = ctx.buffer(reserve=nrm.nbytes)
            self.albedo = ctx.buffer(reserve=alb.nbytes)
            self.uv = ctx.buffer(reserve=tex.nbytes)
            rebuild = True
        self.positions.write(pos)
        self.normals.write(nrm)
        self.albedo.write(alb)
        self.uv.write(tex)
        if self.faces_cached is None or self.faces_cached.shape != f.shape or not np.array_equal(self.faces_cached, f):
            if self.indices is not None:
                self.indices.release()
            self.indices = ctx.buffer(np.ascontiguousarray(f, dtype="u4"))
            self.faces_cached = f.copy()
            rebuild = True
        if rebuild or self.vao is None:
            if self.vao is not None:
                self.vao.release()
            self.vao = ctx.vertex_array(
                self.prog,
                [(self.positions, "3f", "in_position"), (self.normals, "3f", "in_normal"), (self.albedo, "3f", "in_albedo"),
                 (self.uv, "2f", "in_uv")],
                index_buffer=self.indices,
                index_element_size=4,
            )

    def draw(self, draw, cam: Camera, lighting: Lighting, mat: Material, bg, size, samples, cull_back=False,
             detail=None) -> np.ndarray:
        """Render a ``surface.DrawList``: its opaque groups, then its blended ones over them."""
        import moderngl

        samples = max(1, min(samples, int(self.ctx.max_samples)))
        msaa, resolve = self._framebuffer(size, samples)
        self._upload(draw.vertices, draw.faces, draw.normals, draw.albedo, draw.uv)
        w, h = size
        mvp = cam.projection_matrix(w / h) @ cam.view_matrix()
        prog = self.prog
        prog["mvp"].write(mvp.T.astype("f4").tobytes())  # GLSL wants column-major
        prog["eye"].value = tuple(cam.eye)
        lights = world_lights(cam, lighting)
        prog["light_dir"].write(np.array([d for d, _ in lights], dtype="f4").tobytes())
        prog["light_color"].write(np.array([c for _, c in lights], dtype="f4").tobytes())
        prog["sky"].value = tuple(lighting.sky)
        prog["ground"].value = tuple(lighting.ground)
        prog["world_up"].value = tuple(cam.basis[1])
        prog["wrap"].value = tuple(mat.wrap)
        prog["specular"].value = float(mat.specular)
        prog["shininess"].value = float(mat.shininess)
        msaa.use()
        # the background is given in display (sRGB) values, like the shader's output
        msaa.clear(float(bg[0]), float(bg[1]), float(bg[2]), 1.0, depth=1.0)
        self.ctx.enable(moderngl.DEPTH_TEST)
        if cull_back:
            self.ctx.front_face = "ccw"
            self.ctx.cull_face = "back"
            self.ctx.enable(moderngl.CULL_FACE)
        else:
            self.ctx.disable(moderngl.CULL_FACE)
        prog["tex"].value = 0
        detail_tex = None
        if detail is not None:
            detail_tex = self.ctx.texture((detail.shape[1], detail.shape[0]), 3, np.ascontiguousarray(detail).tobytes(),
                                          dtype="f4")
            detail_tex.build_mipmaps()
            detail_tex.use(location=1)
        prog["detail_tex"].value = 1
        prog["use_detail"].value = 0.0 if detail is None else 1.0
        for group in draw.groups:
            prog["base"].value = tuple(group.base)
            prog["own"].value = 1.0 if group.own else 0.0
            prog["use_tex"].value = 0.0 if group.texture is None else 1.0
            self._texture(group.texture).use(location=0)
            if group.blended:  # a shell: over what is drawn, not hiding what comes after
                self.ctx.enable(moderngl.BLEND)
                self.ctx.blend_func = moderngl.SRC_ALPHA, moderngl.ONE_MINUS_SRC_ALPHA
                msaa.depth_mask = False
            self.vao.render(moderngl.TRIANGLES, vertices=3 * group.count, first=3 * group.start)
            if group.blended:
                self.ctx.disable(moderngl.BLEND)
                msaa.depth_mask = True
        self.ctx.copy_framebuffer(resolve, msaa)
        if detail_tex is not None:
            detail_tex.release()
        data = resolve.read(components=3, alignment=1)
        return np.frombuffer(data, dtype=np.uint8).reshape(h, w, 3)[::-1].copy()


_RENDERER: _GLRenderer | None = None
_FAILURE: GLUnavailable | None = None


def _gl_renderer() -> _GLRenderer:
    """The process's GL renderer, made on first use; a failure is remembered, not retried."""
    global _RENDERER, _FAILURE
    if _RENDERER is None:
        if _FAILURE is not None:
            raise _FAILURE
        try:
            _RENDERER = _GLRenderer()
        except GLUnavailable as exc:
            _FAILURE = exc
            raise
    return _RENDERER


def save_png(image, path) -> Path:
    """Write an ``(H, W, 3)`` uint8 image as PNG, atomically; return the path."""
    from PIL import Image

    a = check_image(image)
    path = Path(path)
    with atomic_path(path, suffix=".png") as tmp:
        Image.fromarray(np.ascontiguousarray(a)).save(tmp, format="PNG")
    return path
