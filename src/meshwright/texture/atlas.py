"""UV atlases and texel samples: where a texture's colours live on the surface.

- :func:`ensure_uvs` keeps a mesh's own UVs when they make a usable atlas (finite, inside
  [0, 1], not degenerate, not overlapping) and otherwise parametrises the mesh with xatlas
  (:func:`xatlas_uvs`), with chart and packing options set from the texture size.
- :func:`texel_samples` rasterises every face in UV space: one :class:`TexelSamples` entry per
  texel centre inside a face, with its 3D point, interpolated normal and the surface area it
  stands for, ready for :func:`meshwright.texture.visibility.visibility` and colour blending.
- :func:`meshwright.texture.bake.bake_texture` (re-exported here) writes the texel colours into
  the image, fills unseen texels and pads the charts.

Conventions (:class:`meshwright.core.mesh.Mesh`): per-corner ``uvs`` (m, 3, 2), u right, v up;
an image row 0 is at the top, so texel ``(i, j)`` of an ``h x w`` texture has its centre at
``uv = ((j + 0.5) / w, 1 - (i + 0.5) / h)``.

xatlas (the atlas generator of Blender's and Godot's light-map bakers) does the charting and
packing; the UV-space rasteriser is numba (:mod:`._uv_raster`, no library lists per-texel
fragments with barycentrics). Reading back a texture uses OpenCV's ``remap`` (bilinear).
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from meshwright.core.checks import check_array, frozen
from meshwright.core.errors import DegenerateGeometryError, ValidationError
from meshwright.core.mesh import Mesh
from meshwright.core.resources import check_memory
from meshwright.texture import _uv_raster
from meshwright.texture.bake import bake_texture
from meshwright.texture.samples import SurfaceSamples

__all__ = [
    "TexelSamples",
    "bake_texture",
    "ensure_uvs",
    "mesh_pieces",
    "sample_texture",
    "texel_samples",
    "texel_uvs",
    "texel_vertex_colours",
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
#: bytes per texel sample: points, normals, barycentrics (3 x 24), area, face (16), ij (16), flag
_BYTES_PER_TEXEL = 105


# -- UV atlases -------------------------------------------------------------------------------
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
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    uvs = _require_uvs(mesh)
    m = mesh.n_faces
    if m == 0:
        return np.zeros(0, dtype=np.int64)
    a = mesh.faces  # half-edge k of a face runs from corner k to corner k + 1
    b = np.roll(mesh.faces, -1, axis=1)
    ua = uvs
    ub = np.roll(uvs, -1, axis=1)
    swap = a > b  # orient every edge from its smaller vertex index
    lo, hi = np.where(swap, b, a).ravel(), np.where(swap, a, b).ravel()
    ulo = np.where(swap[..., None], ub, ua).reshape(-1, 2)
    uhi = np.where(swap[..., None], ua, ub).reshape(-1, 2)
    key = lo * np.int64(mesh.n_vertices) + hi
    order = np.argsort(key, kind="stable")
    k = key[order]
    same = k[1:] == k[:-1]
    e0, e1 = order[:-1][same], order[1:][same]  # consecutive half-edges of one edge
    glued = (ulo[e0] == ulo[e1]).all(axis=1) & (uhi[e0] == uhi[e1]).all(axis=1)
    f0, f1 = e0[glued] // 3, e1[glued] // 3
    graph = coo_matrix((np.ones(len(f0)), (f0, f1)), shape=(m, m))
    _, labels = connected_components(graph, directed=False)
    return labels.astype(np.int64)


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


# -- texel samples ----------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class TexelSamples:
    """One surface sample per texel of a UV atlas.

    Attributes:
        samples: :class:`~meshwright.texture.samples.SurfaceSamples`: the point on the surface
            at each texel centre (mesh unit), the interpolated unit normal, the surface area the
            texel stands for (the face's area shared by its texels, unit²) and the face index.
        ij: (n, 2) int64 texel (row, column), row 0 at the top of the image.
        size: (height, width) of the texture, texels.
        barycentric: (n, 3) float64 barycentric coordinates of the point in its face (corner
            order of ``mesh.faces``).
        covered: (n,) bool: True where the texel centre lies inside the face; False for the one
            texel given to each face too small in UV space to contain a texel centre (its
            centroid's texel; such a texel may also belong to another face).
        face_chart: (m,) int64 chart label of every face (:func:`uv_charts`): unseen texels
            are filled only from texels of the same chart.
    """

    samples: SurfaceSamples
    ij: np.ndarray
    size: tuple[int, int]
    barycentric: np.ndarray | None = None
    covered: np.ndarray | None = None
    face_chart: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = len(self.samples)
        object.__setattr__(
            self, "ij", frozen(check_array(self.ij, "ij", shape=(n, 2), dtype=np.int64))
        )
        height, width = _size(self.size)
        object.__setattr__(self, "size", (height, width))
        if n and (
            self.ij.min() < 0 or self.ij[:, 0].max() >= height or self.ij[:, 1].max() >= width
        ):
            raise ValidationError(f"`ij` must index a {height} x {width} texture")
        if self.barycentric is not None:
            bary = check_array(self.barycentric, "barycentric", shape=(n, 3), dtype=np.float64)
            object.__setattr__(self, "barycentric", frozen(bary))
        if self.covered is not None:
            cov = np.asarray(self.covered, dtype=bool)
            if cov.shape != (n,):
                raise ValidationError(f"`covered` must have shape ({n},), got {cov.shape}")
            object.__setattr__(self, "covered", frozen(cov))
        if self.face_chart is not None:
            chart = np.asarray(self.face_chart, dtype=np.int64)
            if chart.ndim != 1 or (n and self.samples.face.max() >= len(chart)):
                raise ValidationError("`face_chart` must hold a label for every face")
            object.__setattr__(self, "face_chart", frozen(chart))

    def __len__(self) -> int:
        return len(self.samples)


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


def texel_samples(mesh: Mesh, size: int | tuple[int, int]) -> TexelSamples:
    """Rasterise every face in UV space: one surface sample per texel centre it contains.

    A texel centre exactly on a shared edge belongs to one face only (see
    :mod:`meshwright.texture._uv_raster`). Each face too small in UV space to contain a texel
    centre gets the texel of its UV centroid (``covered`` False), so every face is sampled.
    Parts of faces outside [0, 1]² get no texels.

    Args:
        mesh: a mesh with ``uvs`` (m, 3, 2).
        size: texture side, or (height, width), texels.

    Returns:
        :class:`TexelSamples` (sorted by face): points (n, 3) on the surface, unit normals
        interpolated from the mesh's vertex normals (``computed_vertex_normals``, area-weighted
        unless stored; the face normal where they cancel), area per texel (the face's area
        divided among its texels, so the areas add up to the mesh's area, unit²).

    Raises:
        ValidationError: no UVs, non-finite UVs, a bad size.
        ResourceError: the samples would not fit the memory budget.
    """
    uvs = _require_uvs(mesh)
    height, width = _size(size)
    m = mesh.n_faces
    x, y = _texel_coordinates(uvs, height, width)
    counts = np.asarray(_uv_raster.count_texels(x, y, width, height))
    lonely = np.flatnonzero(counts == 0)
    n_main = int(counts.sum())
    n = n_main + len(lonely)
    check_memory(
        n * _BYTES_PER_TEXEL,
        option=f"--texture-size {max(height, width)}",
        what="the texel samples",
        advice="use a smaller texture",
    )
    offsets = np.zeros(m + 1, dtype=np.int64)
    np.cumsum(counts, out=offsets[1:])
    corners = np.ascontiguousarray(mesh.triangles())
    vertex_normals = mesh.computed_vertex_normals()
    corner_normals = np.ascontiguousarray(vertex_normals[mesh.faces])
    face_normals = np.ascontiguousarray(mesh.face_normals())
    ij = np.empty((n, 2), dtype=np.int64)
    bary = np.empty((n, 3))
    points = np.empty((n, 3))
    normals = np.empty((n, 3))
    face = np.empty(n, dtype=np.int64)
    if n_main:
        _uv_raster.fill_texels(
            x, y, width, height, offsets, corners, corner_normals, face_normals,
            face, ij, bary, points, normals,
        )  # fmt: skip
    if len(lonely):
        # faces without a texel centre: the texel of the UV centroid
        cx = x[lonely].mean(axis=1)
        cy = y[lonely].mean(axis=1)
        ij[n_main:, 0] = np.clip(np.rint(cy), 0, height - 1).astype(np.int64)
        ij[n_main:, 1] = np.clip(np.rint(cx), 0, width - 1).astype(np.int64)
        bary[n_main:] = 1.0 / 3.0
        points[n_main:] = corners[lonely].mean(axis=1)
        mixed = corner_normals[lonely].sum(axis=1)
        length = np.linalg.norm(mixed, axis=1, keepdims=True)
        normals[n_main:] = np.where(
            length > 1e-12, mixed / np.maximum(length, 1e-300), face_normals[lonely]
        )
        face[n_main:] = lonely
    per_face = np.maximum(counts, 0)
    per_face[lonely] = 1
    area = (mesh.face_areas() / per_face)[face]
    covered = np.zeros(n, dtype=bool)
    covered[:n_main] = True
    return TexelSamples(
        SurfaceSamples(points, normals, area, face),
        ij,
        (height, width),
        bary,
        covered,
        uv_charts(mesh),
    )


def texel_uvs(texels: TexelSamples) -> np.ndarray:
    """(n, 2) float64 UV of each texel centre: ``((j + 0.5) / w, 1 - (i + 0.5) / h)``."""
    height, width = texels.size
    ij = texels.ij
    return np.column_stack([(ij[:, 1] + 0.5) / width, 1.0 - (ij[:, 0] + 0.5) / height])


def texel_vertex_colours(mesh: Mesh, texels: TexelSamples, colours: np.ndarray) -> np.ndarray:
    """Per-vertex colours interpolated at the texels (barycentric in each texel's face).

    Args:
        mesh: the mesh the texels were made from.
        texels: from :func:`texel_samples` (with barycentrics).
        colours: (n_vertices, c) per-vertex values (e.g. RGB 0-255).

    Returns:
        (n_texels, c) float64 interpolated values.
    """
    if texels.barycentric is None:
        raise ValidationError("the texel samples carry no barycentric coordinates")
    values = np.asarray(colours, dtype=np.float64)
    if values.ndim != 2 or len(values) != mesh.n_vertices:
        raise ValidationError(
            f"`colours` must have one row per vertex ({mesh.n_vertices}), got {values.shape}"
        )
    corners = mesh.faces[texels.samples.face]  # (n, 3)
    out = np.zeros((len(texels), values.shape[1]))
    for k in range(3):
        out += texels.barycentric[:, k, None] * values[corners[:, k]]
    return out


def sample_texture(image: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Bilinear lookup of an image at UV coordinates (clamped at the image border).

    Args:
        image: (h, w, c) or (h, w) image, row 0 at the top.
        uv: (..., 2) texture coordinates, u right, v up ([0, 1] spans the image; pixel centres
            at ((j + 0.5) / w, 1 - (i + 0.5) / h)).

    Returns:
        (..., c) (or (...)) float64 values.
    """
    img = np.asarray(image)
    coords = np.asarray(uv, dtype=np.float64)
    if coords.shape[-1] != 2:
        raise ValidationError(f"`uv` must end in 2 coordinates, got shape {coords.shape}")
    h, w = img.shape[:2]
    flat = coords.reshape(-1, 2)
    x = np.clip(flat[:, 0] * w - 0.5, 0.0, w - 1.0)
    y = np.clip((1.0 - flat[:, 1]) * h - 0.5, 0.0, h - 1.0)
    x0 = np.minimum(np.floor(x).astype(np.int64), max(w - 2, 0))
    y0 = np.minimum(np.floor(y).astype(np.int64), max(h - 2, 0))
    x1 = np.minimum(x0 + 1, w - 1)
    y1 = np.minimum(y0 + 1, h - 1)
    fx = x - x0
    fy = y - y0
    if img.ndim == 3:
        fx = fx[:, None]
        fy = fy[:, None]
    src = img  # indexed first, then promoted to float64 by the weights
    top = src[y0, x0] * (1.0 - fx) + src[y0, x1] * fx
    bottom = src[y1, x0] * (1.0 - fx) + src[y1, x1] * fx
    out = top * (1.0 - fy) + bottom * fy
    return out.reshape(coords.shape[:-1] + img.shape[2:])
