"""Headless shaded renders of meshes and point clouds, for reports and for checking by eye.

:func:`render` returns an image; :func:`render_to_png` renders and saves it atomically.

- Meshes: coloured by their UV texture, their vertex colours, plain grey, the height along the
  up axis or any scalar vertex/face attribute through a colormap (``color_by``); flat (one
  normal a face, default: shows the facets of measured surfaces) or smooth shading; lit by a
  headlight and a key light from the upper left (:data:`meshwright.report.gl.LIGHTING`);
  two-sided, so inconsistently wound faces still look right.
- Point clouds: round splats of ``point_size`` pixels, unlit, in their colours or coloured by
  height or an attribute.
- Colour-mapped pictures (height, scalar attributes) carry a colour bar at the right: the
  range, a middle value and the unit (the object's for height and lengths such as deviation
  or error, ``meta["attribute_units"]`` where stated, px for disparities). Integer labels
  (``segment``, ``cluster``, ``scan``, ``source``, ...) get the categorical palette of
  :mod:`meshwright.report.legend` (unassigned ``-1`` grey) and a label legend instead.
- ``up="auto"`` picks the up axis from the file type and how the data rests
  (:func:`meshwright.report.views.choose_up`) and logs the choice (``--verbose``).
- Nothing is drawn blank: a mesh whose faces all have zero area, an empty cloud and a view
  with nothing in it raise (:class:`BlankPictureError` for the last).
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

from meshwright.core import progress
from meshwright.core.camera import Camera
from meshwright.core.errors import ValidationError
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.report import gl, raster
from meshwright.report.images import apply_colormap, colormap_table, finite_range, save_image
from meshwright.report.legend import (
    ColorBar,
    Legend,
    attach_panel,
    categories_of,
    category_colors,
    draw_legend,
    is_categorical,
    panel_width,
    title_of,
)
from meshwright.report.views import (
    View,
    camera_matrices,
    choose_up,
    framed_matrices,
    parse_view,
    resolve_up,
    up_basis,
)

__all__ = [
    "BACKENDS",
    "CATEGORICAL",
    "BlankPictureError",
    "View",
    "backend_for",
    "parse_view",
    "render",
    "render_to_png",
]

BACKENDS = ("auto", "egl", "software")
GREY = 0.72
_MAX_FRAMING_POINTS = 400_000
_MIN_ROBUST_FRAMING = 1000  # fewer points than this are always framed whole
_MAX_SIZE = 8192
#: ``colormap`` names that ask for the categorical label palette.
CATEGORICAL = ("categorical", "labels", "tab10", "tab20")
_LEGEND_MIN_HEIGHT = 32  # pictures less tall than this get no legend (no room for text)
_LEGEND_MAX_SHARE = 0.3  # a legend takes at most this share of the width for its title
#: Attribute names (or parts of them) whose values are lengths in the object's unit.
LENGTH_ATTRIBUTES = ("deviation", "distance", "dist", "error", "residual", "height",
                     "elevation", "depth", "offset", "displacement", "thickness")  # fmt: skip


class BlankPictureError(ValidationError):
    """The render would be an empty picture (nothing of the object in view)."""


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
    if arr.ndim != 1 or not (np.issubdtype(arr.dtype, np.number) or arr.dtype == bool):
        raise ValidationError(
            f"`color_by` {owner} attribute `{name}` must be one scalar a {owner}, "
            f"got shape {arr.shape}"
        )
    return arr


def attribute_unit(obj: Mesh | PointCloud, name: str) -> str | None:
    """The unit of attribute ``name`` for its colour bar: ``meta["attribute_units"][name]``
    if the object states it, ``px`` for disparities, the object's length unit for lengths
    (deviation, distance, error, residual, height, depth, ...), else None."""
    units = (obj.meta or {}).get("attribute_units") or {}
    if isinstance(units, dict) and units.get(name):
        return str(units[name])
    low = name.lower()
    if "disparity" in low:
        return "px"
    if any(word in low for word in LENGTH_ATTRIBUTES):
        return obj.unit
    return None


def _mapped(
    values: np.ndarray,
    name: str,
    unit: str | None,
    colormap: str | None,
    value_range: Sequence[float] | None,
    *,
    labels_allowed: bool = True,
) -> tuple[np.ndarray, Legend]:
    """(n, 3) float colours in [0, 1] of ``values`` and the legend that explains them."""
    wanted = None if colormap is None else str(colormap).lower()
    if wanted in CATEGORICAL or (
        wanted is None and labels_allowed and is_categorical(name, values)
    ):
        arr = np.asarray(values)
        if wanted in CATEGORICAL:
            finite = arr[np.isfinite(arr)] if arr.dtype.kind == "f" else arr
            if not labels_allowed or not np.all(finite == np.round(finite)):
                raise ValidationError(
                    f"`colormap={colormap!r}` needs integer labels; `{name}` holds fractional "
                    "values (use a continuous colormap such as viridis)"
                )
            if arr.dtype.kind == "f":
                arr = np.where(np.isfinite(arr), arr, -1)
        return category_colors(arr) / 255.0, categories_of(arr, name)
    cmap = "viridis" if wanted is None else str(colormap)
    vals = np.asarray(values, dtype=np.float64)
    lo, hi = finite_range(vals, value_range)
    below = above = False
    if value_range is None:
        lo, hi, below, above = _robust_range(vals, lo, hi)
    rgb = apply_colormap(vals, colormap=cmap, value_range=(lo, hi))
    bar = ColorBar(colormap_table(cmap), lo, hi, title_of(name, unit), below, above)
    return rgb / 255.0, bar


def _robust_range(values: np.ndarray, lo: float, hi: float) -> tuple[float, float, bool, bool]:
    """The colour range of ``values``: min and max, except far stray values.

    As for the framing: when the full range is more than 3x that of the central 99 % of the
    values, the range ends half the central range beyond it; the values outside share the end
    colours (and the colour bar says ``<`` / ``>``).
    """
    finite = values[np.isfinite(values)]
    if finite.size < _MIN_ROBUST_FRAMING:
        return lo, hi, False, False
    step = max(1, finite.size // _MAX_FRAMING_POINTS)
    p_lo, p_hi = (float(v) for v in np.percentile(finite[::step], [0.5, 99.5]))
    central = p_hi - p_lo
    if central <= 0 or hi - lo <= 3.0 * central:
        return lo, hi, False, False
    new_lo, new_hi = max(lo, p_lo - 0.5 * central), min(hi, p_hi + 0.5 * central)
    return new_lo, new_hi, new_lo > lo, new_hi < hi


def _mesh_colors(
    mesh: Mesh,
    color_by: str,
    up: str,
    colormap: str | None,
    value_range: Sequence[float] | None,
) -> tuple[np.ndarray | None, bool, Legend | None]:
    """(m, 3, 3) float corner colours in [0, 1] (None with textured=True), and the legend."""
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
        return None, True, None
    if mode in ("vertex", "colors"):
        if mesh.vertex_colors is None:
            raise ValidationError(f"`color_by={color_by!r}` needs a mesh with `vertex_colors`")
        return mesh.vertex_colors[faces].astype(np.float64) / 255.0, False, None
    if mode in ("grey", "gray", "none"):
        return np.full((mesh.n_faces, 3, 3), GREY), False, None
    if mode == "height":
        values = mesh.vertices @ up_basis(up)[2]
        rgb, legend = _mapped(
            values, "height", mesh.unit, colormap, value_range, labels_allowed=False
        )
        return rgb[faces], False, legend
    if mode in mesh.vertex_attributes:
        values = _scalar(mesh.vertex_attributes[mode], "vertex", mode)
        rgb, legend = _mapped(values, mode, attribute_unit(mesh, mode), colormap, value_range)
        return rgb[faces], False, legend
    if mode in mesh.face_attributes:
        values = _scalar(mesh.face_attributes[mode], "face", mode)
        rgb, legend = _mapped(values, mode, attribute_unit(mesh, mode), colormap, value_range)
        return np.repeat(rgb[:, None, :], 3, axis=1), False, legend
    names = [*mesh.vertex_attributes, *mesh.face_attributes]
    raise ValidationError(
        f"unknown `color_by` {color_by!r} for a mesh; use auto, texture, vertex, grey, height"
        + (f" or an attribute ({', '.join(names)})" if names else "")
    )


def _cloud_colors(
    cloud: PointCloud,
    color_by: str,
    up: str,
    colormap: str | None,
    value_range: Sequence[float] | None,
) -> tuple[np.ndarray, Legend | None]:
    """(n, 3) float point colours in [0, 1], and the legend."""
    mode = color_by
    if mode == "auto":
        mode = "colors" if cloud.colors is not None else "height"
    if mode in ("colors", "vertex"):
        if cloud.colors is None:
            raise ValidationError(f"`color_by={color_by!r}` needs a point cloud with `colors`")
        return cloud.colors.astype(np.float64) / 255.0, None
    if mode in ("grey", "gray", "none"):
        return np.full((len(cloud), 3), GREY), None
    if mode == "height":
        values = cloud.points @ up_basis(up)[2]
        return _mapped(values, "height", cloud.unit, colormap, value_range, labels_allowed=False)
    if mode in cloud.attributes:
        values = _scalar(cloud.attributes[mode], "point", mode)
        return _mapped(values, mode, attribute_unit(cloud, mode), colormap, value_range)
    names = list(cloud.attributes)
    raise ValidationError(
        f"unknown `color_by` {color_by!r} for a point cloud; use auto, colors, grey, height"
        + (f" or an attribute ({', '.join(names)})" if names else "")
    )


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
    source: str | os.PathLike[str] | None = None,
    shading: str = "flat",
    color_by: str = "auto",
    colormap: str | None = None,
    value_range: Sequence[float] | None = None,
    legend: bool = True,
    point_size: float = 3.0,
    background: str | Sequence[int] = "white",
    fov_deg: float = 30.0,
    projection: str = "perspective",
    backend: str = "auto",
) -> np.ndarray:
    """Render a mesh or point cloud headless.

    Args:
        obj: a :class:`Mesh` (at least one face of non-zero area) or :class:`PointCloud` (at
            least one point).
        view: preset name, ``"az=<deg>,el=<deg>"`` or a :class:`View`; ignored with ``camera``.
        camera: render what this camera sees instead (its size unless width/height given).
        width, height: image size in pixels, legend included; default 800 x 600 (or the
            camera's size, the legend then added at the right).
        up: world axis pointing up on screen: ``"+z"`` (default), ``"+y"``, ``"-y"``, ...,
            or ``"auto"``: chosen from ``source``'s file type and the data (see
            :func:`meshwright.report.views.choose_up`; the choice is logged with
            ``--verbose``).
        source: the file ``obj`` was read from: a hint for ``up="auto"`` and named in errors.
        shading: ``"flat"`` (face normals) or ``"smooth"`` (vertex normals; the mesh's own
            if stored, else area-weighted), meshes only.
        color_by: ``"auto"`` (texture, else vertex colours / point colours, else grey for
            meshes and height for clouds), ``"texture"``, ``"vertex"`` / ``"colors"``,
            ``"grey"``, ``"height"`` (coordinate along ``up``) or the name of a scalar vertex,
            face or point attribute.
        colormap: for height and attributes: a name from ``images.COLORMAPS`` (continuous,
            with a colour bar), ``"categorical"`` (the label palette, with a legend), or None
            (default: labels such as ``segment`` / ``cluster`` / ``scan`` / ``source``
            categorical, everything else viridis).
        value_range: (low, high) for a continuous colormap, in the attribute's unit; default
            min/max, or without far stray values (full range over 3x the central 99 %'s: the
            range then ends half the central range beyond it, and the bar writes ``<`` / ``>``
            at the clamped ends).
        legend: beside a colour-mapped picture, a colour bar with the value range and unit
            (or the label legend); the picture keeps its size (the view gets narrower), a
            camera render keeps its pixels (the legend is added at the right).
        point_size: splat diameter in pixels (point clouds).
        background: ``"white"``, ``"transparent"`` or an RGB triple (0..255).
        fov_deg: vertical field of view in degrees (perspective views).
        projection: ``"perspective"`` or ``"orthographic"`` (preset/az-el views).
        backend: ``"auto"``, ``"egl"`` or ``"software"``.

    Returns:
        (h, w, 3) uint8 RGB, row 0 at the top; (h, w, 4) RGBA with a transparent background.

    Raises:
        ValidationError: empty cloud, mesh without faces or whose faces all have zero area,
        bad option. BlankPictureError: nothing of the object is in view (a camera looking
        away). DependencyError: ``backend="egl"`` without EGL.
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
    points = _drawn_points(obj, source)
    if str(up).strip().lower() == "auto":
        up, why = choose_up(points, source, obj.meta)
        progress.debug(f"up axis {up} (chosen automatically: {why})")
    else:
        up = resolve_up(up)
    colors: np.ndarray | None
    if isinstance(obj, Mesh):
        colors, textured, spec = _mesh_colors(obj, color_by, up, colormap, value_range)
    else:
        colors, spec = _cloud_colors(obj, color_by, up, colormap, value_range)
        textured = False
    if camera is not None:
        if not isinstance(camera, Camera):
            raise ValidationError(
                f"`camera` must be a meshwright Camera, got {type(camera).__name__}"
            )
        w = _size(width, camera.width, "width")
        h = _size(height, camera.height, "height")
    else:
        w, h = _size(width, 800, "width"), _size(height, 600, "height")
    panel_w = 0
    if spec is not None and legend and h >= _LEGEND_MIN_HEIGHT:
        panel_w = panel_width(spec, h, max_width=int(_LEGEND_MAX_SHARE * w))
    carve = camera is None and panel_w and w - panel_w >= max(panel_w, 16)
    view_w = w - panel_w if carve else w
    if camera is not None:
        V, P, view_w, h = camera_matrices(camera, _framing_points(points), width=w, height=h)
        ortho = False
    else:
        V, P, ortho = framed_matrices(
            _framing_points(points),
            parse_view(view),
            width=view_w,
            height=h,
            up=up,
            fov_deg=fov_deg,
            projection=projection,
        )
    chosen = backend_for(backend)
    if isinstance(obj, Mesh):
        rgba = _render_mesh(
            obj, V, P, view_w, h, ortho, chosen, shading=shading, colors=colors, textured=textured
        )
    else:
        assert colors is not None
        rgba = _render_points(obj.points, colors, V, P, view_w, h, ortho, chosen, point_size)
    if not np.any(rgba[..., 3] > 0):
        what = "mesh" if isinstance(obj, Mesh) else "point cloud"
        where = "the camera's view" if camera is not None else "the view"
        raise BlankPictureError(
            f"{_prefix(source)}the picture would be blank: no part of the {what} lies inside "
            f"{where} (everything is clipped)"
        )
    image = _compose(rgba, bg, transparent)
    if panel_w and spec is not None:
        panel_bg = np.round(bg * 255).astype(int) if not transparent else (255, 255, 255)
        panel = draw_legend(spec, h, width=panel_w, background=tuple(panel_bg))
        image = attach_panel(image, panel, transparent=transparent)
    return image


def _prefix(source: str | os.PathLike[str] | None) -> str:
    return f"{source}: " if source is not None else ""


def _drawn_points(obj: Mesh | PointCloud, source: str | os.PathLike[str] | None) -> np.ndarray:
    """The points that will be drawn; a clear error when nothing would be."""
    name = _prefix(source)
    if isinstance(obj, PointCloud):
        if len(obj) == 0:
            raise ValidationError(f"{name}nothing to render: an empty point cloud (no points)")
        return obj.points
    if obj.n_faces == 0:
        raise ValidationError(f"{name}nothing to render: got a mesh without faces")
    points = obj.vertices[np.unique(obj.faces)]
    tri = obj.vertices[obj.faces]
    areas = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    extent = float(np.ptp(points, axis=0).max()) if len(points) else 0.0
    if not np.any(areas > 1e-12 * max(extent, 1e-300) ** 2):
        raise ValidationError(
            f"{name}nothing to render: all {obj.n_faces:,} faces of the mesh have zero area "
            "(degenerate triangles)"
        )
    return points


def _render_points(
    points: np.ndarray,
    colors: np.ndarray,
    V: np.ndarray,
    P: np.ndarray,
    w: int,
    h: int,
    ortho: bool,
    chosen: str,
    point_size: float,
) -> np.ndarray:
    eye = _to_eye(V, points)
    if chosen == "egl":
        return gl.render_gl(
            kind="points",
            positions=eye,
            colors=colors,
            proj=P,
            width=w,
            height=h,
            ortho=ortho,
            point_size=point_size,
        )
    clip = np.hstack([eye, np.ones((len(eye), 1))]) @ P.T
    frags = raster.rasterize_points(clip, width=w, height=h, point_size=point_size)
    rgba = np.zeros((h, w, 4))
    hit = frags.index >= 0
    rgba[hit, :3] = colors[frags.index[hit]]
    rgba[hit, 3] = 1.0
    return rgba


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
    colors: np.ndarray | None,
    textured: bool,
) -> np.ndarray:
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
