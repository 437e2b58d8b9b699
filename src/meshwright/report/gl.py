"""OpenGL backend of :mod:`meshwright.report.render`: moderngl on a headless EGL context.

``moderngl.create_standalone_context(backend="egl")`` runs on Mesa llvmpipe on machines
without a GPU (the default x11 backend needs a display and fails headless). One context is
made per process on first use and kept; if it cannot be made, :func:`gl_available` says so
and the renderer falls back to :mod:`meshwright.report.raster`.

The shaders take eye-space positions and normals computed in float64 on the CPU (so large
survey coordinates lose no precision in float32) and the projection matrix; the lighting
formula is :data:`LIGHTING` and is shared with the software path. Triangles get 4x MSAA.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from meshwright.core.errors import DependencyError

if TYPE_CHECKING:  # pragma: no cover
    import moderngl


@dataclass(frozen=True)
class Lighting:
    """Headlight + key light, both in eye space; colour = base * light, clamped to 1.

    Attributes:
        ambient: constant term.
        headlight: weight of the light at the camera (``max(n . v, 0)``, v towards the eye).
        key: weight of the key light from the upper left (``max(n . key_dir, 0)``).
        key_dir: (3,) unit direction towards the key light, eye space (x right, y up, z back).
    """

    ambient: float = 0.22
    headlight: float = 0.55
    key: float = 0.35
    key_dir: tuple[float, float, float] = (-0.5, 0.7, 0.5)

    def direction(self) -> np.ndarray:
        d = np.asarray(self.key_dir, dtype=np.float64)
        return d / np.linalg.norm(d)


LIGHTING = Lighting()

_TRI_VS = """
#version 330
uniform mat4 proj;
in vec3 in_pos;
in vec3 in_normal;
in vec3 in_color;
in vec2 in_uv;
out vec3 v_pos;
out vec3 v_normal;
out vec3 v_color;
out vec2 v_uv;
void main() {
    v_pos = in_pos;
    v_normal = in_normal;
    v_color = in_color;
    v_uv = in_uv;
    gl_Position = proj * vec4(in_pos, 1.0);
}
"""

_TRI_FS = """
#version 330
uniform bool ortho;
uniform bool textured;
uniform sampler2D tex;
uniform vec3 key_dir;
uniform vec3 weights;
in vec3 v_pos;
in vec3 v_normal;
in vec3 v_color;
in vec2 v_uv;
out vec4 f_color;
void main() {
    vec3 view = ortho ? vec3(0.0, 0.0, 1.0) : normalize(-v_pos);
    vec3 n = length(v_normal) > 1e-12 ? normalize(v_normal) : view;
    if (dot(n, view) < 0.0) n = -n;
    float light = weights.x + weights.y * max(dot(n, view), 0.0)
                + weights.z * max(dot(n, key_dir), 0.0);
    vec3 base = textured ? texture(tex, vec2(v_uv.x, 1.0 - v_uv.y)).rgb : v_color;
    f_color = vec4(min(base * light, vec3(1.0)), 1.0);
}
"""

_PT_VS = """
#version 330
uniform mat4 proj;
uniform float point_size;
in vec3 in_pos;
in vec3 in_color;
out vec3 v_color;
void main() {
    v_color = in_color;
    gl_Position = proj * vec4(in_pos, 1.0);
    gl_PointSize = point_size;
}
"""

_PT_FS = """
#version 330
in vec3 v_color;
out vec4 f_color;
void main() {
    vec2 d = gl_PointCoord - vec2(0.5);
    if (dot(d, d) > 0.25) discard;
    f_color = vec4(v_color, 1.0);
}
"""

_state: dict[str, Any] = {}


def _context() -> moderngl.Context:
    if "ctx" in _state:
        return _state["ctx"]
    if "error" in _state:
        raise DependencyError(_state["error"])
    try:
        import moderngl
    except ImportError as exc:
        _state["error"] = f"moderngl is not installed ({exc}); run `pip install moderngl`"
        raise DependencyError(_state["error"]) from None
    try:
        ctx = moderngl.create_standalone_context(backend="egl")  # type: ignore[arg-type]
        programs = {
            "tri": ctx.program(vertex_shader=_TRI_VS, fragment_shader=_TRI_FS),
            "pt": ctx.program(vertex_shader=_PT_VS, fragment_shader=_PT_FS),
        }
    except Exception as exc:  # glcontext raises bare Exception for a missing EGL / GL 3.3
        _state["error"] = (
            f"no OpenGL 3.3 context through EGL ({exc}); install Mesa's EGL "
            "(Debian: `apt-get install libegl1 libgl1-mesa-dri`) or render with "
            "backend='software'"
        )
        raise DependencyError(_state["error"]) from None
    _state.update(programs, ctx=ctx)
    return ctx


def require_gl() -> None:
    """Make the EGL context if needed.

    Raises:
        DependencyError: saying why no context could be made and how to get one.
    """
    _context()


def gl_available() -> bool:
    """Whether an EGL OpenGL context can be made in this process (tried once, then cached)."""
    try:
        _context()
    except DependencyError:
        return False
    return True


def _f32(array: np.ndarray) -> bytes:
    return np.ascontiguousarray(array, dtype=np.float32).tobytes()


def render_gl(
    *,
    kind: str,
    positions: np.ndarray,
    colors: np.ndarray,
    proj: np.ndarray,
    width: int,
    height: int,
    ortho: bool,
    normals: np.ndarray | None = None,
    uvs: np.ndarray | None = None,
    texture: np.ndarray | None = None,
    point_size: float = 3.0,
    lighting: Lighting = LIGHTING,
) -> np.ndarray:
    """Draw eye-space triangles or points; returns (h, w, 4) float64 premultiplied RGBA.

    Args:
        kind: ``"triangles"`` or ``"points"``.
        positions: (k, 3) float64 eye-space positions (k = 3 m corners for triangles).
        colors: (k, 3) float64 RGB in [0, 1].
        proj: (4, 4) float64 projection matrix.
        width, height: image size, pixels.
        ortho: whether ``proj`` is orthographic (view vector constant).
        normals: (k, 3) float64 eye-space normals (triangles).
        uvs: (k, 2) float64 texture coordinates (v up) when ``texture`` is given.
        texture: (th, tw, 3) uint8, row 0 at the top.
        point_size: splat diameter in pixels (points).
        lighting: light weights and key direction.

    Raises:
        DependencyError: no EGL context.
    """
    import moderngl

    ctx = _context()
    samples = min(4, ctx.max_samples) if kind == "triangles" else 0
    resources: list[Any] = []
    try:
        color_rb = ctx.renderbuffer((width, height), 4, samples=samples)
        depth_rb = ctx.depth_renderbuffer((width, height), samples=samples)
        fbo = ctx.framebuffer([color_rb], depth_rb)
        resources += [color_rb, depth_rb, fbo]
        fbo.use()
        ctx.viewport = (0, 0, width, height)
        ctx.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.disable(moderngl.CULL_FACE | moderngl.BLEND)
        proj_bytes = _f32(proj.T)
        if kind == "triangles":
            prog = _state["tri"]
            prog["proj"].write(proj_bytes)
            prog["ortho"].value = bool(ortho)
            prog["key_dir"].value = tuple(lighting.direction())
            prog["weights"].value = (lighting.ambient, lighting.headlight, lighting.key)
            textured = texture is not None and uvs is not None
            prog["textured"].value = textured
            k = positions.shape[0]
            uv = uvs if textured and uvs is not None else np.zeros((k, 2))
            nrm = normals if normals is not None else np.zeros((k, 3))
            data = np.hstack([positions, nrm, colors, uv])
            vbo = ctx.buffer(_f32(data))
            resources.append(vbo)
            vao = ctx.vertex_array(
                prog, [(vbo, "3f 3f 3f 2f", "in_pos", "in_normal", "in_color", "in_uv")]
            )
            resources.append(vao)
            if textured:
                assert texture is not None
                tex = ctx.texture(
                    (texture.shape[1], texture.shape[0]),
                    3,
                    np.ascontiguousarray(texture, dtype=np.uint8).tobytes(),
                )
                tex.build_mipmaps()
                tex.filter = (moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR)
                tex.repeat_x = tex.repeat_y = False
                resources.append(tex)
                tex.use(0)
                prog["tex"].value = 0
            vao.render(moderngl.TRIANGLES)
        else:
            prog = _state["pt"]
            prog["proj"].write(proj_bytes)
            prog["point_size"].value = float(min(max(point_size, 1.0), 255.0))
            ctx.enable(moderngl.PROGRAM_POINT_SIZE)
            vbo = ctx.buffer(_f32(np.hstack([positions, colors])))
            resources.append(vbo)
            vao = ctx.vertex_array(prog, [(vbo, "3f 3f", "in_pos", "in_color")])
            resources.append(vao)
            vao.render(moderngl.POINTS)
        if samples:
            out_rb = ctx.renderbuffer((width, height), 4)
            out_fbo = ctx.framebuffer([out_rb])
            resources += [out_rb, out_fbo]
            ctx.copy_framebuffer(out_fbo, fbo)
        else:
            out_fbo = fbo
        raw = out_fbo.read(components=4, alignment=1)
    finally:
        for res in reversed(resources):
            res.release()
    rgba = np.frombuffer(raw, dtype=np.uint8).reshape(height, width, 4)[::-1]
    return rgba.astype(np.float64) / 255.0
