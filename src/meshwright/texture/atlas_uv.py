"""UV atlases for texturing: check a mesh's own UVs, or make new ones with xatlas.

- :func:`ensure_uvs` keeps a mesh's own UVs when they make a usable atlas (finite, inside
  [0, 1], not degenerate, not overlapping: :func:`uv_problem`) and otherwise parametrises the
  mesh with xatlas (:func:`xatlas_uvs`), charting pieces of the mesh separately (xatlas'
  time grows much faster than the mesh), checking every piece's charts and packing them for
  the texture size.
- :func:`uv_charts` (UV-connected faces) and :func:`uv_claims` (faces per texel centre) are
  the checks of an atlas.

Conventions (:class:`meshwright.core.mesh.Mesh`): per-corner ``uvs`` (m, 3, 2), u right, v up;
an image row 0 is at the top, so texel ``(i, j)`` of an ``h x w`` texture has its centre at
``uv = ((j + 0.5) / w, 1 - (i + 0.5) / h)``.

xatlas (the atlas generator of Godot's light-map baker) charts and packs each piece; the
pieces are placed by a skyline rectangle packer written here (xatlas' packer, given the
pieces as one UV mesh, overlapped charts of different pieces and took 13 s at 493k faces).
"""

from __future__ import annotations

import math
import time
import warnings
from typing import Any

import numpy as np

from meshwright.core.errors import DegenerateGeometryError, ValidationError
from meshwright.core.mesh import Mesh
from meshwright.texture import _uv_raster

__all__ = [
    "ensure_uvs",
    "mesh_pieces",
    "uv_charts",
    "uv_claims",
    "uv_problem",
    "xatlas_uvs",
]

#: chart-area limit, in faces: xatlas' chart growing and parametrisation grow faster than
#: linearly with the chart size (a 20k-face sphere: 8 s unlimited, 0.7 s with ~300 per chart)
FACES_PER_CHART = 300
#: largest piece of a mesh charted by one xatlas call (see :func:`xatlas_uvs`)
PIECE_FACES = 8000
#: pieces whose xatlas charts stay invalid down to this size get one chart per face
MIN_PIECE_FACES = 64
#: largest side, texels, of a piece's atlas packed by xatlas at full density (coarser beyond)
PACK_SPAN = 1024
#: share of the texture the charts are first sized to cover (then scaled to fit)
UTILIZATION_GUESS = 0.6
#: share of the UV area that may lie outside [0, 1] or be shared by several faces
UV_TOLERANCE = 0.01
#: share of faces that may have zero UV area
DEGENERATE_TOLERANCE = 0.1
#: resolution of the overlap test of input UVs
OVERLAP_CHECK_SIZE = 512


def _size(size: Any) -> tuple[int, int]:
    if isinstance(size, (tuple, list, np.ndarray)):
        if len(size) != 2:
            raise ValidationError(f"a texture size is a side or (height, width), got {size!r}")
        return _positive_int(size[0], "height"), _positive_int(size[1], "width")
    side = _positive_int(size, "size")
    return side, side


def _positive_int(value: Any, name: str, *, zero: bool = False) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValidationError(f"`{name}` must be an integer, got {value!r}")
    if value < (0 if zero else 1):
        raise ValidationError(f"`{name}` must be {'>= 0' if zero else '>= 1'}, got {value}")
    return int(value)


def _require_uvs(mesh: Mesh) -> np.ndarray:
    if mesh.uvs is None:
        raise ValidationError("the mesh has no UVs: make an atlas first (ensure_uvs)")
    uvs = np.asarray(mesh.uvs, dtype=np.float64)
    if not np.isfinite(uvs).all():
        raise ValidationError("the mesh's UVs have non-finite coordinates")
    return uvs


def _uv_area(uvs: np.ndarray) -> np.ndarray:
    """(m,) unsigned area of each face in UV space (unit square = 1)."""
    e1 = uvs[:, 1] - uvs[:, 0]
    e2 = uvs[:, 2] - uvs[:, 0]
    return 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])


def _texel_coordinates(uvs: np.ndarray, height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """(m, 3) x and y of every corner in texel units (texel (i, j) centred at x = j, y = i)."""
    x = np.ascontiguousarray(uvs[:, :, 0] * width - 0.5, dtype=np.float64)
    y = np.ascontiguousarray((1.0 - uvs[:, :, 1]) * height - 0.5, dtype=np.float64)
    return x, y


def uv_claims(mesh: Mesh, size: int | tuple[int, int]) -> np.ndarray:
    """How many faces claim each texel centre (0: background, 1: chart, > 1: overlap).

    Args:
        mesh: a mesh with ``uvs``.
        size: texture side, or (height, width), texels.

    Returns:
        (height, width) int32 count of faces whose UV triangle contains each texel centre
        (the fill rule of :func:`texel_samples`: shared edges and vertices count once).
    """
    uvs = _require_uvs(mesh)
    height, width = _size(size)
    x, y = _texel_coordinates(uvs, height, width)
    return np.asarray(_uv_raster.claim_image(x, y, width, height))


def uv_charts(mesh: Mesh) -> np.ndarray:
    """Chart label of every face: faces sharing an edge with the same UVs at both ends.

    Args:
        mesh: a mesh with ``uvs``.

    Returns:
        (m,) int64 labels 0..k-1 of the UV-connected components (charts).
    """
    uvs = _require_uvs(mesh)
    if mesh.n_faces == 0:
        return np.zeros(0, dtype=np.int64)
    a = mesh.faces.ravel()  # half-edge 3 f + k runs from corner k to corner k + 1 of face f
    b = mesh.faces[:, [1, 2, 0]].ravel()
    key = np.minimum(a, b) * np.int64(mesh.n_vertices) + np.maximum(a, b)
    order = np.argsort(key)
    return np.asarray(_uv_raster.glue_charts(mesh.faces, uvs, order, key[order]))


def uv_problem(mesh: Mesh) -> str | None:
    """Why a mesh's UVs do not make a usable texture atlas, or None when they do.

    Checks: finite; at most 1 % of the UV area outside the unit square (a few corners just
    outside, as in many hand-made atlases, are accepted); at most 10 % of the faces with zero
    UV area; at most 1 % of the covered texels (at 512 x 512) claimed by several faces
    (overlapping or mirrored charts cannot hold a different colour per surface element).

    Args:
        mesh: the mesh; ``uvs`` (m, 3, 2) per corner.

    Returns:
        A message naming the problem and its size, or None.
    """
    if mesh.uvs is None:
        return "the mesh has no UVs"
    uvs = np.asarray(mesh.uvs)
    bad = int((~np.isfinite(uvs)).sum())
    if bad:
        return f"the mesh's UVs have {bad} non-finite coordinates"
    area = _uv_area(uvs)
    total = float(area.sum())
    if total <= 1e-12:
        return "the mesh's UVs are degenerate (zero UV area)"
    flat = area <= 1e-6 * total / max(len(area), 1)
    if flat.mean() > DEGENERATE_TOLERANCE:
        return f"{int(flat.sum())} of {len(area)} faces have zero area in the mesh's UVs"
    outside_faces = ((uvs < 0.0) | (uvs > 1.0)).any(axis=(1, 2))
    outside = float(area[outside_faces].sum()) / total
    if outside > UV_TOLERANCE:
        lo, hi = float(uvs.min()), float(uvs.max())
        return (
            f"{100 * outside:.1f} % of the UV area lies outside [0, 1] (the UVs span "
            f"{lo:.3g} to {hi:.3g})"
        )
    claims = uv_claims(mesh, OVERLAP_CHECK_SIZE)
    covered = int((claims > 0).sum())
    shared = int((claims > 1).sum())
    if covered and shared / covered > UV_TOLERANCE:
        return (
            f"the mesh's UV charts overlap ({100 * shared / covered:.1f} % of the covered "
            "texels belong to several faces)"
        )
    return None


def _atlas_padding(texture_size: int) -> int:
    """Gap between xatlas charts, texels: room for 4-texel dilation and a few mip levels."""
    return max(4, texture_size // 512)


def mesh_pieces(mesh: Mesh, max_faces: int = PIECE_FACES) -> list[np.ndarray]:
    """Split the faces into compact pieces of at most ``max_faces`` (recursive bisection).

    Each split halves a piece at the median of its face centroids along the longest side of
    its bounding box.

    Returns:
        A list of (k,) int64 face index arrays that together hold every face once.
    """
    centroids = mesh.triangles().mean(axis=1)
    done: list[np.ndarray] = []
    todo = [np.arange(mesh.n_faces, dtype=np.int64)]
    while todo:
        idx = todo.pop()
        if len(idx) <= max_faces:
            done.append(idx)
            continue
        c = centroids[idx]
        axis = int(np.argmax(c.max(axis=0) - c.min(axis=0)))
        order = idx[np.argsort(c[:, axis], kind="stable")]
        half = len(order) // 2
        todo += [order[half:], order[:half]]
    return done[::-1]


def _face_charts(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every face its own chart, laid flat without distortion: (3f, 2) lengths, (f, 3)."""
    tri = vertices[faces]
    e1 = tri[:, 1] - tri[:, 0]
    e2 = tri[:, 2] - tri[:, 0]
    l1 = np.linalg.norm(e1, axis=1)
    u = np.divide(e1, l1[:, None], out=np.zeros_like(e1), where=l1[:, None] > 0)
    x2 = np.einsum("ij,ij->i", e2, u)
    y2 = np.linalg.norm(e2 - x2[:, None] * u, axis=1)
    flat = np.zeros((len(faces), 3, 2))
    flat[:, 1, 0] = l1
    flat[:, 2, 0] = x2
    flat[:, 2, 1] = y2
    return flat.reshape(-1, 2), np.arange(3 * len(faces), dtype=np.int64).reshape(-1, 3)


def _charts_valid(atlas: Any, lengths: np.ndarray, indices: np.ndarray) -> bool:
    """Whether no chart of a piece has flipped faces and no two faces overlap in UV."""
    uv = lengths[indices]
    e1 = uv[:, 1] - uv[:, 0]
    e2 = uv[:, 2] - uv[:, 0]
    signed = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    eps = 1e-9 * float(np.abs(signed).max(initial=0.0))
    for k in range(atlas.chart_count):
        s = signed[np.asarray(atlas.get_mesh_chart(0, k).faces, dtype=np.int64)]
        if (s > eps).any() and (s < -eps).any():
            return False
    lo = uv.reshape(-1, 2).min(axis=0)
    extent = float((uv.reshape(-1, 2).max(axis=0) - lo).max()) or 1.0
    unit = (uv - lo) / extent
    x, y = _texel_coordinates(unit, OVERLAP_CHECK_SIZE, OVERLAP_CHECK_SIZE)
    claims = _uv_raster.claim_image(x, y, OVERLAP_CHECK_SIZE, OVERLAP_CHECK_SIZE)
    return bool(claims.max(initial=0) <= 1)


def _piece_charts(
    vertices: np.ndarray,
    faces: np.ndarray,
    faces_per_chart: int,
    texels_per_unit: float,
    padding: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, bool]:
    """xatlas atlas of one piece at ``texels_per_unit`` (texels per mesh length unit).

    Returns (k, 2) chart-vertex positions in texels, (f, 3) chart-vertex indices per face,
    the atlas size (width, height) in texels, the number of charts, and whether the charts
    are valid (xatlas 0.0.11 sometimes returns an orthographic chart with flipped faces for a
    curved cap; the caller then splits the piece).
    """
    import xatlas

    used, inverse = np.unique(faces, return_inverse=True)
    local = inverse.reshape(-1, 3)
    v = vertices[used]
    lo, hi = v.min(axis=0), v.max(axis=0)
    scale = float((hi - lo).max())
    if not scale > 0:
        return (*_face_blocks(vertices, faces, texels_per_unit, padding), len(faces), True)
    # xatlas works in float32 with absolute tolerances: hand it a unit-sized piece
    positions = ((v - 0.5 * (lo + hi)) / scale).astype(np.float32)
    atlas = xatlas.Atlas()
    atlas.add_mesh(positions, local.astype(np.uint32))
    chart = xatlas.ChartOptions()
    if len(faces) > 2 * faces_per_chart:
        tri = positions.astype(np.float64)[local]
        area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
        chart.max_chart_area = float(area.sum() * faces_per_chart / len(faces))
    # packing time grows with the atlas size: pack at <= 1/PACK_COARSENING of the density and
    # scale up (uniformly: the charts stay apart and the gaps grow alike)
    coarse = float(max(1, math.ceil(texels_per_unit * scale / PACK_SPAN)))
    pack = xatlas.PackOptions()
    pack.texels_per_unit = float(texels_per_unit * scale / coarse)
    pack.padding = math.ceil(padding / coarse)
    pack.bilinear = True
    atlas.generate(chart, pack)
    if atlas.atlas_count < 1:  # every face degenerate: no charts
        return (*_face_blocks(vertices, faces, texels_per_unit, padding), len(faces), True)
    vmapping, indices, uv = atlas[0]
    if (
        atlas.atlas_count != 1
        or indices.shape != local.shape
        or not np.array_equal(vmapping[indices], local)
    ):  # pragma: no cover - xatlas keeps the face order in one atlas
        raise DegenerateGeometryError("xatlas changed the faces of the mesh")
    size = np.array([atlas.width, atlas.height], dtype=np.float64)
    texels = uv.astype(np.float64) * size * coarse
    indices = indices.astype(np.int64)
    valid = _charts_valid(atlas, texels, indices)
    return texels, indices, size * coarse, int(atlas.chart_count), valid


def _face_blocks(
    vertices: np.ndarray, faces: np.ndarray, texels_per_unit: float, padding: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every face its own chart, laid flat and shelf-packed: like :func:`_piece_charts`."""
    lengths, indices = _face_charts(vertices, faces)
    corners = lengths.reshape(-1, 3, 2) * texels_per_unit
    sizes = corners.max(axis=1) + 1.0
    offsets, extent = _shelf_pack(sizes, float(padding))
    placed = corners + offsets[:, None, :]
    return placed.reshape(-1, 2), indices, extent


def _skyline(sizes: np.ndarray, gap: float, bin_width: float) -> tuple[np.ndarray, np.ndarray]:
    """Bottom-left skyline packing of rectangles into a strip ``bin_width`` wide.

    Rectangles (k, 2) grow by ``gap`` (half on each side, so neighbours end up ``gap`` apart
    and the border ``gap / 2`` away); tallest first, each where its top ends lowest (then
    leftmost). Returns (k, 2) lower-left offsets of the rectangles and the (width, height)
    used.
    """
    cell = sizes + gap
    skyline = [(0.0, math.inf, 0.0)]  # segments (x0, x1, height), left to right
    offsets = np.zeros((len(sizes), 2))
    width = height = 0.0
    for i in np.argsort(-(cell[:, 1] * 1e6 + cell[:, 0]), kind="stable"):
        w, h = float(cell[i, 0]), float(cell[i, 1])
        best_top, best_x = math.inf, 0.0
        for j, (x, _, _) in enumerate(skyline):
            if x + w > bin_width + 1e-9:
                break
            # the rectangle rests on the highest segment under [x, x + w)
            top = max(seg[2] for seg in skyline[j:] if seg[0] < x + w - 1e-9)
            if top + h < best_top - 1e-9:
                best_top, best_x = top + h, x
        if not math.isfinite(best_top):  # wider than the strip: on top of everything
            best_x, best_top = 0.0, max(seg[2] for seg in skyline) + h
        offsets[i] = (best_x + 0.5 * gap, best_top - h + 0.5 * gap)
        width = max(width, best_x + w)
        height = max(height, best_top)
        end = best_x + w
        merged: list[tuple[float, float, float]] = []
        for x0, x1, y in skyline:
            if x1 <= best_x + 1e-9 or x0 >= end - 1e-9:
                merged.append((x0, x1, y))
                continue
            if x0 < best_x - 1e-9:
                merged.append((x0, best_x, y))
            if x1 > end + 1e-9:
                merged.append((end, x1, y))
        merged.append((best_x, end, best_top))
        skyline = sorted(merged)
    return offsets, np.array([width, height])


def _shelf_pack(sizes: np.ndarray, gap: float) -> tuple[np.ndarray, np.ndarray]:
    """Place rectangles (k, 2) (width, height) ``gap`` apart (skyline packing), trying several
    strip widths for the squarest result.

    Returns (k, 2) lower-left offsets and the (width, height) of the whole.
    """
    if len(sizes) == 0:
        return np.zeros((0, 2)), np.zeros(2)
    cell = sizes + gap
    base = math.sqrt(float((cell[:, 0] * cell[:, 1]).sum()))
    widest = float(cell[:, 0].max())
    best: tuple[np.ndarray, np.ndarray] | None = None
    for factor in np.linspace(0.8, 1.5, 15):
        placed = _skyline(sizes, gap, max(widest, factor * base))
        if best is None or placed[1].max() < best[1].max():
            best = placed
    assert best is not None
    return best


def _upright(texels: np.ndarray, extent: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Turn a block by 90 degrees when it is taller than wide (rows pack wide blocks better)."""
    if extent[1] <= extent[0]:
        return texels, extent
    turned = np.column_stack([texels[:, 1], extent[0] - texels[:, 0]])
    return turned, extent[::-1].copy()


def _halves(mesh: Mesh, idx: np.ndarray) -> list[np.ndarray]:
    c = mesh.triangles()[idx].mean(axis=1)
    axis = int(np.argmax(c.max(axis=0) - c.min(axis=0)))
    order = idx[np.argsort(c[:, axis], kind="stable")]
    return [order[: len(order) // 2], order[len(order) // 2 :]]


def xatlas_uvs(
    mesh: Mesh,
    *,
    texture_size: int = 2048,
    padding: int | None = None,
    faces_per_chart: int = FACES_PER_CHART,
    piece_faces: int = PIECE_FACES,
) -> Mesh:
    """Parametrise a mesh with xatlas: per-corner UVs on the original vertices and faces.

    xatlas' charting time grows much faster than the mesh (a 123k-face face relief: 204 s in
    one call; it also crashed on an 82k-face sphere), so the mesh is cut into compact pieces of
    at most ``piece_faces`` faces (:func:`mesh_pieces`). xatlas charts and packs each piece
    (charts limited to about ``faces_per_chart`` faces) at one common texel density, with
    ``padding`` + 1 texels between charts (default padding max(4, size / 512)), bilinear-safe;
    a piece whose charts come back invalid (flipped or overlapping faces, which xatlas 0.0.11
    produces for some curved caps) is split in two and charted again (down to 64 faces, then
    one chart per face). The pieces' atlases are then placed side by side in rows (shelf
    packing) and the whole is scaled uniformly to the unit square (charts stay apart; the gaps
    scale alike). xatlas' own packer is not used across pieces: packing its UV-mesh input
    overlapped charts of different pieces.

    xatlas splits vertices along chart seams; its vertex mapping is undone here, so the result
    keeps the input's ``vertices`` and ``faces`` (and attributes) and gets ``uvs`` (m, 3, 2) per
    corner. The atlas keeps its aspect ratio inside the unit square; v runs up. Any texture of
    the input is dropped.

    Args:
        mesh: the mesh (at least one face with non-zero area).
        texture_size: side of the texture the atlas is packed for, texels.
        padding: gap between charts, texels.
        faces_per_chart: chart size limit (pieces with more than twice that many faces).
        piece_faces: largest piece handed to xatlas at once.

    Returns:
        The mesh with xatlas ``uvs`` and no texture; ``meta["uv_atlas"]`` holds the piece and
        chart counts, the share of the texture the charts cover, the padding and the seconds.

    Raises:
        DegenerateGeometryError: no face with non-zero area.
    """
    size = _positive_int(texture_size, "texture_size")
    areas = mesh.face_areas()
    if mesh.n_faces == 0 or not (areas > 0).any():
        raise DegenerateGeometryError("the mesh has no face with non-zero area: no UV atlas")
    pad = _atlas_padding(size) if padding is None else _positive_int(padding, "padding", zero=True)
    _positive_int(faces_per_chart, "faces_per_chart")
    _positive_int(piece_faces, "piece_faces")
    t0 = time.perf_counter()
    # texel density that fills about UTILIZATION_GUESS of the texture; scaled to fit at the end
    density = size * math.sqrt(UTILIZATION_GUESS / float(areas.sum()))
    queue = mesh_pieces(mesh, piece_faces)[::-1]
    pieces: list[np.ndarray] = []
    blocks: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    n_charts = 0
    resplit = 0
    while queue:
        idx = queue.pop()
        texels, indices, extent, count, valid = _piece_charts(
            mesh.vertices, mesh.faces[idx], faces_per_chart, density, pad + 1
        )
        if not valid:
            if len(idx) > MIN_PIECE_FACES:  # smaller pieces get flatter charts
                queue += _halves(mesh, idx)[::-1]
                resplit += 1
                continue
            texels, indices, extent = _face_blocks(mesh.vertices, mesh.faces[idx], density, pad + 1)
            count = len(idx)
        texels, extent = _upright(texels, extent)
        pieces.append(idx)
        blocks.append((texels, indices, extent))
        n_charts += count
    t_charts = time.perf_counter() - t0
    # the pieces' atlases side by side, pad + 1 texels apart
    offsets, whole = _shelf_pack(np.array([b[2] for b in blocks]), float(pad + 1))
    side = float(whole.max())
    uvs = np.empty((mesh.n_faces, 3, 2))
    for idx, (texels, indices, _), offset in zip(pieces, blocks, offsets, strict=True):
        corner = (texels[indices] + offset) / side  # (f, 3, 2), xatlas y runs down
        uvs[idx, :, 0] = corner[..., 0]
        uvs[idx, :, 1] = 1.0 - corner[..., 1]
    np.clip(uvs, 0.0, 1.0, out=uvs)
    seconds = time.perf_counter() - t0
    meta = dict(mesh.meta)
    meta["uv_atlas"] = {
        "method": "xatlas",
        "pieces": len(pieces),
        "pieces_split_again": resplit,
        "charts": n_charts,
        "utilization": float(_uv_area(uvs).sum()),
        "texels_per_unit": density * size / side,
        "padding_texels": (pad + 1) * size / side,
        "seconds_charts": t_charts,
        "seconds": seconds,
    }
    return mesh.replace(uvs=uvs, texture=None, meta=meta)


def ensure_uvs(mesh: Mesh, *, texture_size: int = 2048) -> tuple[Mesh, str]:
    """The mesh with a usable UV atlas: its own UVs when they are one, else xatlas'.

    The input UVs are kept when :func:`uv_problem` finds nothing wrong (a note counts the few
    corners just outside [0, 1], whose parts of the faces are not baked); otherwise a note says
    why and :func:`xatlas_uvs` makes a new atlas for ``texture_size``.

    Args:
        mesh: a mesh with at least one face.
        texture_size: side of the texture, texels (sets xatlas' resolution and padding).

    Returns:
        (mesh with ``uvs``, ``"input"`` or ``"xatlas"``). With ``"input"`` the mesh is returned
        unchanged (texture included); with ``"xatlas"`` it has new UVs and no texture.

    Raises:
        DegenerateGeometryError: the mesh has no faces (or none with area, for xatlas).
    """
    _positive_int(texture_size, "texture_size")
    if mesh.n_faces == 0:
        raise DegenerateGeometryError("the mesh has no faces: nothing to put a texture on")
    if mesh.uvs is not None:
        problem = uv_problem(mesh)
        if problem is None:
            uvs = np.asarray(mesh.uvs)
            outside = (uvs < 0.0) | (uvs > 1.0)
            if outside.any():
                reach = float(np.maximum(-uvs, uvs - 1.0).max())
                warnings.warn(
                    f"{int(outside.any(axis=2).sum())} UV corners lie outside [0, 1] (by up to "
                    f"{reach:.3g}): the texture covers only the parts inside",
                    stacklevel=2,
                )
            return mesh, "input"
        warnings.warn(f"{problem}: made a new UV atlas with xatlas", stacklevel=2)
    return xatlas_uvs(mesh, texture_size=texture_size), "xatlas"
