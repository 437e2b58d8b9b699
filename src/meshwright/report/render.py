"""Headless shaded renders of meshes and point clouds, for reports and for checking by eye.

:func:`render` returns an image; :func:`render_to_png` renders and saves it atomically.

- Meshes: coloured by their UV texture, their vertex colours, plain grey, the height along the
  up axis or any scalar vertex/face attribute through a colormap (``color_by``); flat (one
  normal a face, default: shows the facets of measured surfaces) or smooth shading; lit by a
  headlight and a key light from the upper left (:data:`meshwright.report.gl.LIGHTING`);
  two-sided, so inconsistently wound faces still look right.
- Point clouds: round splats of ``point_size`` pixels, unlit, in their colours or coloured by
  height or an attribute.
- Views: presets ``front``, ``back``, ``left``, ``right``, ``top``, ``bottom``, ``iso``
  (default), or ``az=<deg>,el=<deg>`` (see :mod:`meshwright.report.views` for the axes and the
  ``up`` convention); the object's extent is framed automatically. Or a meshwright
  :class:`Camera`: the picture is what that camera sees (OpenCV convention, distortion
  ignored), pixel-aligned with its photos.
- Background: white (default), any RGB triple, or ``"transparent"`` (RGBA output).
- Backends: ``"egl"`` (moderngl on a headless EGL context, Mesa llvmpipe without a GPU, 4x
  MSAA), ``"software"`` (the numpy z-buffer of :mod:`meshwright.report.raster`, no
  anti-aliasing) or ``"auto"`` (default: EGL when it works, else software; the environment
  variable ``MESHWRIGHT_RENDER_BACKEND`` overrides ``"auto"``). Both apply the same projection
  and lighting, so their pictures agree up to edge anti-aliasing.

Example:
    >>> import trimesh
    >>> from meshwright.core.mesh import Mesh
    >>> image = render(Mesh.from_trimesh(trimesh.creation.icosphere()), width=64, height=48)
    >>> image.shape, image.dtype.name
    ((48, 64, 3), 'uint8')
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from meshwright.core.camera import Camera
from meshwright.core.errors import ValidationError
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.report import gl, raster
from meshwright.report.images import apply_colormap, save_image
from meshwright.report.views import View, camera_matrices, framed_matrices, parse_view, up_basis

__all__ = ["BACKENDS", "View", "backend_for", "parse_view", "render", "render_to_png"]

BACKENDS = ("auto", "egl", "software")
GREY = 0.72
_MAX_FRAMING_POINTS = 400_000
_MIN_ROBUST_FRAMING = 1000  # fewer points than this are always framed whole
_MAX_SIZE = 8192


def backend_for(backend: str = "auto") -> str:
    """The backend a render with ``backend`` would use: ``"egl"`` or ``"software"``.

    Raises:
        DependencyError: ``backend="egl"`` and no EGL context can be made.
    """
    chosen = backend
    if backend == "auto":
        chosen = os.environ.get("MESHWRIGHT_RENDER_BACKEND", "auto").strip().lower() or "auto"
        if chosen not in BACKENDS:
            raise ValidationError(
                f"MESHWRIGHT_RENDER_BACKEND must be one of {', '.join(BACKENDS)}, got {chosen!r}"
            )
    elif backend not in BACKENDS:
        raise ValidationError(f"`backend` must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if chosen == "auto":
        return "egl" if gl.gl_available() else "software"
    if chosen == "egl":
        gl.require_gl()
    return chosen


def _size(value: int | None, default: int, name: str) -> int:
    if value is None:
        return default
    if isinstance(value, bool) or not float(value).is_integer() or not 1 <= value <= _MAX_SIZE:
        raise ValidationError(f"`{name}` must be an integer number of pixels in [1, {_MAX_SIZE}]")
    return int(value)


def _background(background: str | Sequence[int]) -> tuple[np.ndarray, bool]:
    if isinstance(background, str):
        if background == "white":
            return np.ones(3), False
        if background == "transparent":
            return np.zeros(3), True
        raise ValidationError(
            f"`background` must be 'white', 'transparent' or an RGB triple, got {background!r}"
        )
    rgb = np.asarray(background, dtype=np.float64)
    if rgb.shape != (3,) or not np.all((rgb >= 0) & (rgb <= 255)):
        raise ValidationError(
            f"`background` RGB must be three values in 0..255, got {background!r}"
        )
    return rgb / 255.0, False


def _scalar(values: np.ndarray, owner: str, name: str) -> np.ndarray:
    arr = np.asarray(values)
    if arr.ndim != 1 or not np.issubdtype(arr.dtype, np.number):
        raise ValidationError(
            f"`color_by` {owner} attribute `{name}` must be one scalar a {owner}, "
            f"got shape {arr.shape}"
        )
    return arr.astype(np.float64)


def _mesh_colors(
    mesh: Mesh, color_by: str, up: str, colormap: str, value_range: Sequence[float] | None
) -> tuple[np.ndarray | None, bool]:
    """(m, 3, 3) float corner colours in [0, 1], or None with textured=True."""
    faces = mesh.faces
    mode = color_by
    if mode == "auto":
        if mesh.texture is not None and mesh.uvs is not None:
            mode = "texture"
        else:
            mode = "vertex" if mesh.vertex_colors is not None else "grey"
    if mode == "texture":
        if mesh.texture is None or mesh.uvs is None:
            raise ValidationError("`color_by='texture'` needs a mesh with `texture` and `uvs`")
        return None, True
    if mode in ("vertex", "colors"):
        if mesh.vertex_colors is None:
            raise ValidationError(f"`color_by={color_by!r}` needs a mesh with `vertex_colors`")
        return mesh.vertex_colors[faces].astype(np.float64) / 255.0, False
    if mode in ("grey", "gray", "none"):
        return np.full((mesh.n_faces, 3, 3), GREY), False
    if mode == "height":
        values = mesh.vertices @ up_basis(up)[2]
        rgb = apply_colormap(values, colormap=colormap, value_range=value_range)
        return rgb[faces].astype(np.float64) / 255.0, False
    if mode in mesh.vertex_attributes:
        values = _scalar(mesh.vertex_attributes[mode], "vertex", mode)
        rgb = apply_colormap(values, colormap=colormap, value_range=value_range)
        return rgb[faces].astype(np.float64) / 255.0, False
    if mode in mesh.face_attributes:
        values = _scalar(mesh.face_attributes[mode], "face", mode)
        rgb = apply_colormap(values, colormap=colormap, value_range=value_range)
        return np.repeat(rgb[:, None, :], 3, axis=1).astype(np.float64) / 255.0, False
    names = [*mesh.vertex_attributes, *mesh.face_attributes]
    raise ValidationError(
        f"unknown `color_by` {color_by!r} for a mesh; use auto, texture, vertex, grey, height"
        + (f" or an attribute ({', '.join(names)})" if names else "")
    )


def _cloud_colors(
    cloud: PointCloud, color_by: str, up: str, colormap: str, value_range: Sequence[float] | None
) -> np.ndarray:
    """(n, 3) float point colours in [0, 1]."""
    mode = color_by
    if mode == "auto":
        mode = "colors" if cloud.colors is not None else "height"
    if mode in ("colors", "vertex"):
        if cloud.colors is None:
            raise ValidationError(f"`color_by={color_by!r}` needs a point cloud with `colors`")
        return cloud.colors.astype(np.float64) / 255.0
    if mode in ("grey", "gray", "none"):
        return np.full((len(cloud), 3), GREY)
    if mode == "height":
        values = cloud.points @ up_basis(up)[2]
    elif mode in cloud.attributes:
        values = _scalar(cloud.attributes[mode], "point", mode)
    else:
        names = list(cloud.attributes)
        raise ValidationError(
            f"unknown `color_by` {color_by!r} for a point cloud; use auto, colors, grey, height"
            + (f" or an attribute ({', '.join(names)})" if names else "")
        )
    return apply_colormap(values, colormap=colormap, value_range=value_range) / 255.0


def _framing_points(points: np.ndarray) -> np.ndarray:
    """The points the view is framed on: all of them, except far stray points.

    When the full bounding box is more than 3x the box of the central 99 % of the points
    along some axis (a far background, reprojection outliers), points more than half the
    central extent outside the central box are left out of the framing (not of the picture),
    so the object fills the view.
    """
    step = max(1, int(np.ceil(points.shape[0] / _MAX_FRAMING_POINTS)))
    sample = points[::step]
    if len(sample) >= _MIN_ROBUST_FRAMING:
        lo, hi = np.percentile(sample, [0.5, 99.5], axis=0)
        central = np.maximum(hi - lo, 1e-12 * np.abs(hi).max(initial=1.0))
        full = points.max(axis=0) - points.min(axis=0)
        if np.any(full > 3.0 * central):
            margin = 0.5 * central.max()
            inside = np.all((sample >= lo - margin) & (sample <= hi + margin), axis=1)
            return sample[inside]
    if step == 1:
        return points
    extremes = np.concatenate([points.argmin(axis=0), points.argmax(axis=0)])
    return np.concatenate([sample, points[extremes]])


def _to_eye(V: np.ndarray, points: np.ndarray) -> np.ndarray:
    return points @ V[:3, :3].T + V[:3, 3]


def _shade_software(
    frags: raster.Fragments,
    eye: np.ndarray,
    normals: np.ndarray,
    colors: np.ndarray | None,
    uvs: np.ndarray | None,
    texture: np.ndarray | None,
    ortho: bool,
) -> np.ndarray:
    """Deferred shading of the z-buffer: (h, w, 4) premultiplied RGBA in [0, 1]."""
    h, w = frags.index.shape
    out = np.zeros((h * w, 4))
    covered = np.flatnonzero(frags.index.ravel() >= 0)
    if covered.size == 0:
        return out.reshape(h, w, 4)
    f = frags.index.ravel()[covered]
    b = frags.weights.reshape(-1, 3)[covered]
    pos = np.einsum("ik,ikj->ij", b, eye[f])
    n = np.einsum("ik,ikj->ij", b, normals[f])
    if ortho:
        view = np.broadcast_to(np.array([0.0, 0.0, 1.0]), pos.shape)
    else:
        view = -pos / np.linalg.norm(pos, axis=1, keepdims=True)
    length = np.linalg.norm(n, axis=1, keepdims=True)
    n = np.where(length > 1e-12, n / np.maximum(length, 1e-300), view)
    n = np.where(np.einsum("ij,ij->i", n, view)[:, None] < 0, -n, n)
    lighting = gl.LIGHTING
    light = (
        lighting.ambient
        + lighting.headlight * np.maximum(np.einsum("ij,ij->i", n, view), 0.0)
        + lighting.key * np.maximum(n @ lighting.direction(), 0.0)
    )
    if texture is not None and uvs is not None:
        base = _sample_bilinear(texture, np.einsum("ik,ikj->ij", b, uvs[f]))
    else:
        assert colors is not None
        base = np.einsum("ik,ikj->ij", b, colors[f])
    out[covered, :3] = np.minimum(base * light[:, None], 1.0)
    out[covered, 3] = 1.0
    return out.reshape(h, w, 4)


def _sample_bilinear(texture: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Sample (th, tw, 3) uint8 at (k, 2) uv (v up, texel centres at (i + 0.5) / size)."""
    th, tw = texture.shape[:2]
    x = np.clip(uv[:, 0], 0.0, 1.0) * tw - 0.5
    y = (1.0 - np.clip(uv[:, 1], 0.0, 1.0)) * th - 0.5
    x0 = np.clip(np.floor(x), 0, tw - 1).astype(np.intp)
    y0 = np.clip(np.floor(y), 0, th - 1).astype(np.intp)
    x1, y1 = np.minimum(x0 + 1, tw - 1), np.minimum(y0 + 1, th - 1)
    fx = np.clip(x - x0, 0.0, 1.0)[:, None]
    fy = np.clip(y - y0, 0.0, 1.0)[:, None]
    tex = texture.astype(np.float64) / 255.0
    top = tex[y0, x0] * (1 - fx) + tex[y0, x1] * fx
    bottom = tex[y1, x0] * (1 - fx) + tex[y1, x1] * fx
    return top * (1 - fy) + bottom * fy


def render(
    obj: Mesh | PointCloud,
    *,
    view: str | View = "iso",
    camera: Camera | None = None,
    width: int | None = None,
    height: int | None = None,
    up: str = "+z",
    shading: str = "flat",
    color_by: str = "auto",
    colormap: str = "viridis",
    value_range: Sequence[float] | None = None,
    point_size: float = 3.0,
    background: str | Sequence[int] = "white",
    fov_deg: float = 30.0,
    projection: str = "perspective",
    backend: str = "auto",
) -> np.ndarray:
    """Render a mesh or point cloud headless.

    Args:
        obj: a :class:`Mesh` (at least one face) or :class:`PointCloud` (at least one point).
        view: preset name, ``"az=<deg>,el=<deg>"`` or a :class:`View`; ignored with ``camera``.
        camera: render what this camera sees instead (its size unless width/height given).
        width, height: image size in pixels; default 800 x 600 (or the camera's size).
        up: world axis pointing up on screen: ``"+z"`` (default), ``"+y"``, ``"-y"``, ...
        shading: ``"flat"`` (face normals) or ``"smooth"`` (vertex normals; the mesh's own
            if stored, else area-weighted), meshes only.
        color_by: ``"auto"`` (texture, else vertex colours / point colours, else grey for
            meshes and height for clouds), ``"texture"``, ``"vertex"`` / ``"colors"``,
            ``"grey"``, ``"height"`` (coordinate along ``up``) or the name of a scalar vertex,
            face or point attribute.
        colormap: colormap for height/attribute colouring (see ``images.COLORMAPS``).
        value_range: (low, high) for the colormap, in the attribute's unit; default min/max.
        point_size: splat diameter in pixels (point clouds).
        background: ``"white"``, ``"transparent"`` or an RGB triple (0..255).
        fov_deg: vertical field of view in degrees (perspective views).
        projection: ``"perspective"`` or ``"orthographic"`` (preset/az-el views).
        backend: ``"auto"``, ``"egl"`` or ``"software"``.

    Returns:
        (h, w, 3) uint8 RGB, row 0 at the top; (h, w, 4) RGBA with a transparent background.

    Raises:
        ValidationError: empty object, bad option. DependencyError: ``backend="egl"`` without
        EGL.
    """
    if not isinstance(obj, Mesh | PointCloud):
        raise ValidationError(f"can render a Mesh or PointCloud, got {type(obj).__name__}")
    if shading not in ("flat", "smooth"):
        raise ValidationError(f"`shading` must be 'flat' or 'smooth', got {shading!r}")
    if not isinstance(color_by, str):
        raise ValidationError(f"`color_by` must be a string, got {color_by!r}")
    if not np.isfinite(point_size) or point_size <= 0:
        raise ValidationError(f"`point_size` must be > 0 pixels, got {point_size!r}")
    bg, transparent = _background(background)
    if isinstance(obj, Mesh):
        if obj.n_faces == 0:
            raise ValidationError("nothing to render: got a mesh without faces")
        points = obj.vertices[np.unique(obj.faces)]
    else:
        if len(obj) == 0:
            raise ValidationError("nothing to render: got an empty point cloud")
        points = obj.points
    if camera is not None:
        if not isinstance(camera, Camera):
            raise ValidationError(
                f"`camera` must be a meshwright Camera, got {type(camera).__name__}"
            )
        w = _size(width, camera.width, "width")
        h = _size(height, camera.height, "height")
        V, P, w, h = camera_matrices(camera, _framing_points(points), width=w, height=h)
        ortho = False
    else:
        w, h = _size(width, 800, "width"), _size(height, 600, "height")
        V, P, ortho = framed_matrices(
            _framing_points(points),
            parse_view(view),
            width=w,
            height=h,
            up=up,
            fov_deg=fov_deg,
            projection=projection,
        )
    chosen = backend_for(backend)
    if isinstance(obj, Mesh):
        rgba = _render_mesh(
            obj,
            V,
            P,
            w,
            h,
            ortho,
            chosen,
            shading=shading,
            color_by=color_by,
            up=up,
            colormap=colormap,
            value_range=value_range,
        )
    else:
        colors = _cloud_colors(obj, color_by, up, colormap, value_range)
        eye = _to_eye(V, obj.points)
        if chosen == "egl":
            rgba = gl.render_gl(
                kind="points",
                positions=eye,
                colors=colors,
                proj=P,
                width=w,
                height=h,
                ortho=ortho,
                point_size=point_size,
            )
        else:
            clip = np.hstack([eye, np.ones((len(eye), 1))]) @ P.T
            frags = raster.rasterize_points(clip, width=w, height=h, point_size=point_size)
            rgba = np.zeros((h, w, 4))
            hit = frags.index >= 0
            rgba[hit, :3] = colors[frags.index[hit]]
            rgba[hit, 3] = 1.0
    return _compose(rgba, bg, transparent)


def _render_mesh(
    mesh: Mesh,
    V: np.ndarray,
    P: np.ndarray,
    w: int,
    h: int,
    ortho: bool,
    chosen: str,
    *,
    shading: str,
    color_by: str,
    up: str,
    colormap: str,
    value_range: Sequence[float] | None,
) -> np.ndarray:
    colors, textured = _mesh_colors(mesh, color_by, up, colormap, value_range)
    eye = _to_eye(V, mesh.vertices)[mesh.faces]  # (m, 3, 3)
    if shading == "flat":
        normals = np.repeat((mesh.face_normals() @ V[:3, :3].T)[:, None, :], 3, axis=1)
    else:
        normals = (mesh.computed_vertex_normals() @ V[:3, :3].T)[mesh.faces]
    uvs = mesh.uvs if textured else None
    texture = mesh.texture if textured else None
    if chosen == "egl":
        m = mesh.n_faces
        return gl.render_gl(
            kind="triangles",
            positions=eye.reshape(-1, 3),
            normals=normals.reshape(-1, 3),
            colors=np.zeros((3 * m, 3)) if colors is None else colors.reshape(-1, 3),
            uvs=None if uvs is None else uvs.reshape(-1, 2),
            texture=texture,
            proj=P,
            width=w,
            height=h,
            ortho=ortho,
        )
    clip = np.concatenate([eye, np.ones((*eye.shape[:2], 1))], axis=2) @ P.T
    frags = raster.rasterize_triangles(clip, width=w, height=h)
    return _shade_software(frags, eye, normals, colors, uvs, texture, ortho)


def _compose(rgba: np.ndarray, bg: np.ndarray, transparent: bool) -> np.ndarray:
    """Premultiplied RGBA in [0, 1] over the background, to uint8."""
    alpha = rgba[..., 3:4]
    if transparent:
        rgb = np.divide(rgba[..., :3], alpha, out=np.zeros_like(rgba[..., :3]), where=alpha > 0)
        out = np.concatenate([rgb, alpha], axis=2)
    else:
        out = rgba[..., :3] + (1.0 - alpha) * bg
    return np.clip(np.round(out * 255.0), 0, 255).astype(np.uint8)


def render_to_png(
    obj: Mesh | PointCloud,
    path: str | os.PathLike[str],
    *,
    view: str | View = "iso",
    width: int | None = None,
    height: int | None = None,
    **options: Any,
) -> Path:
    """Render ``obj`` (see :func:`render` for every option) and save it as a PNG, atomically.

    Args:
        obj: a :class:`Mesh` or :class:`PointCloud`.
        path: target ``.png`` file; parent folders are created.
        view, width, height, options: as for :func:`render` (default 800 x 600).

    Returns:
        the path written.
    """
    target = Path(path)
    if target.suffix.lower() != ".png":
        raise ValidationError(f"`path` must end in .png, got {target.name!r}")
    image = render(obj, view=view, width=width, height=height, **options)
    return save_image(image, target)
