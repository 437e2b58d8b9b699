"""Hole filling (seed 000 section 3, "holes filling"): close boundary loops up to a size limit.

Each hole is a boundary loop (:func:`meshwright.surface.topology.boundary_loops`). A hole is
filled by

1. projecting the loop onto the plane that maximises its projected area (the loop's vector-area
   normal; the best-fit plane and the mean normal of the faces along the loop are tried next),
   checking that the projected loop is a simple polygon;
2. a constrained Delaunay triangulation of that polygon with the ``triangle`` library (the loop
   as segments, no Steiner points on them, quality refinement inside so the patch has about the
   loop's edge length);
3. fairing the inner patch vertices: the uniform bi-Laplacian ``L² x = 0`` with the loop and the
   ring of original vertices around it held fixed, so the patch continues the surrounding
   curvature instead of being a flat fan (the membrane/thin-plate fairing of Liepa 2003,
   "Filling holes in meshes", SGP).

A loop that folds over in every tried projection is closed instead by the minimum-area
triangulation of its vertices (dynamic programming, Barequet and Sharir 1995; up to 400 edges).
Patch edges that already exist in the mesh between two loop vertices (a hole with a "waist") are
never added again: such chords are split and the loop re-triangulated, so the result stays
edge-manifold. The longest loop of each connected part is its outer border (left open) when it
spans at least half the part's bounding-box diagonal.

The fairing, the fallback and the simple-polygon test are hand-written (sparse scipy solves):
trimesh's ``fill_holes`` only closes triangles and quads, Open3D's legacy mesh has no hole
filling, and pymeshlab's ``meshing_close_holes`` neither reports which holes stayed open nor why.

Patch vertices get colours, normals and attributes by harmonic interpolation of the loop's values;
patch faces get zero UVs and zero face attributes. Patch faces are appended after the original
faces, in the order of ``HoleFillReport.holes``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.sparse.linalg import spsolve
from scipy.spatial.distance import pdist

from meshwright.core.checks import check_positive
from meshwright.core.errors import ValidationError
from meshwright.core.mesh import Mesh
from meshwright.surface.topology import boundary_loops, require_edit_mesh, vertex_adjacency

__all__ = ["Hole", "HoleFillReport", "fill_holes"]

_CHORD_RETRIES = 4
_MIN_AREA_MAX_EDGES = 400
_BORDER_EXTENT = 0.5  # an outer border spans at least this fraction of its part's diagonal


@dataclass(frozen=True, eq=False)
class Hole:
    """One boundary loop of the input mesh and what :func:`fill_holes` did with it.

    Attributes:
        loop: (L,) int64 vertex indices of the input mesh, ordered along the loop.
        n_edges: L, the number of boundary edges.
        perimeter: loop length, mesh unit.
        diameter: largest distance between two loop vertices, mesh unit (for loops of more than
            2000 vertices the bounding-box diagonal, an upper bound).
        is_border: True when the loop was taken as the outer border of its connected component.
        filled: True when a patch was added.
        reason: ``"filled"`` or why not (border, a size limit, no valid triangulation, ...).
        n_new_vertices / n_new_faces: size of the patch.
        method: ``"cdt"`` (projected constrained Delaunay, refined and faired),
            ``"min-area"`` (the fallback for loops that fold over in every projection), or
            ``""`` when not filled.
    """

    loop: np.ndarray
    n_edges: int
    perimeter: float
    diameter: float
    is_border: bool
    filled: bool
    reason: str
    n_new_vertices: int = 0
    n_new_faces: int = 0
    method: str = ""


@dataclass(frozen=True, eq=False)
class HoleFillReport:
    """All boundary loops found by :func:`fill_holes` (longest first) and the counts."""

    holes: tuple[Hole, ...]

    @property
    def n_borders(self) -> int:
        """Loops kept as outer borders (not counted as holes)."""
        return sum(h.is_border for h in self.holes)

    @property
    def n_found(self) -> int:
        """Holes found (loops that are not outer borders)."""
        return sum(not h.is_border for h in self.holes)

    @property
    def n_filled(self) -> int:
        return sum(h.filled for h in self.holes)

    @property
    def n_left(self) -> int:
        """Holes found but left open."""
        return self.n_found - self.n_filled

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary: counts plus one entry per loop (without the vertex lists)."""
        return {
            "n_borders": self.n_borders,
            "n_holes_found": self.n_found,
            "n_holes_filled": self.n_filled,
            "n_holes_left": self.n_left,
            "holes": [
                {
                    "n_edges": h.n_edges,
                    "perimeter": h.perimeter,
                    "diameter": h.diameter,
                    "is_border": h.is_border,
                    "filled": h.filled,
                    "reason": h.reason,
                    "n_new_vertices": h.n_new_vertices,
                    "n_new_faces": h.n_new_faces,
                    "method": h.method,
                }
                for h in self.holes
            ],
        }


def _diameter(points: np.ndarray) -> float:
    if points.shape[0] > 2000:
        return float(np.linalg.norm(points.max(axis=0) - points.min(axis=0)))
    return float(pdist(points).max())


def _signed_area(xy: np.ndarray) -> float:
    x, y = xy[:, 0], xy[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def _is_simple_polygon(xy: np.ndarray) -> bool:
    """True when the closed polygon ``xy`` (L, 2) has no repeated vertex and no crossing edges."""
    n = xy.shape[0]
    scale = float(np.ptp(xy, axis=0).max())
    if scale == 0:
        return False
    q = np.round(xy / (scale * 1e-9)).astype(np.int64)
    if np.unique(q, axis=0).shape[0] != n:
        return False
    a, b = xy, np.roll(xy, -1, axis=0)
    idx = np.arange(n)
    for start in range(0, n, 512):  # chunks bound the (chunk, n) temporaries
        i = idx[start : start + 512, None]
        p, r = a[i[:, 0]][:, None, :], (b - a)[i[:, 0]][:, None, :]
        s = (b - a)[None, :, :]
        qp = a[None, :, :] - p
        denom = r[..., 0] * s[..., 1] - r[..., 1] * s[..., 0]
        t_num = qp[..., 0] * s[..., 1] - qp[..., 1] * s[..., 0]
        u_num = qp[..., 0] * r[..., 1] - qp[..., 1] * r[..., 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            t, u = t_num / denom, u_num / denom
        cross = (denom != 0) & (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1)
        adjacent = (np.abs(i - idx[None, :]) <= 1) | (np.abs(i - idx[None, :]) == n - 1)
        if np.any(cross & ~adjacent):
            return False
    return True


def _plane_frames(points: np.ndarray, ring_normal: np.ndarray) -> list[np.ndarray]:
    """Candidate projection frames (3, 3): rows u, v, normal."""
    centred = points - points.mean(axis=0)
    vector_area = 0.5 * np.cross(centred, np.roll(centred, -1, axis=0)).sum(axis=0)
    _, _, vt = np.linalg.svd(centred, full_matrices=False)
    frames = []
    for normal in (vector_area, vt[2], ring_normal):
        length = float(np.linalg.norm(normal))
        if length == 0 or not np.isfinite(length):
            continue
        w = normal / length
        helper = np.eye(3)[int(np.argmin(np.abs(w)))]
        u = np.cross(w, helper)
        u /= np.linalg.norm(u)
        frames.append(np.stack([u, np.cross(w, u), w]))
    return frames


def _chords(tris: np.ndarray, n_loop: int) -> np.ndarray:
    """(k, 2) sorted local pairs of loop vertices joined by a patch edge that is not a loop edge."""
    e = np.sort(np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]]), axis=1)
    e = np.unique(e[(e[:, 1] < n_loop)], axis=0)
    gap = e[:, 1] - e[:, 0]
    return e[(gap != 1) & (gap != n_loop - 1)]


def _triangulate_loop(
    points: np.ndarray, ring_normal: np.ndarray, existing: np.ndarray, *, refine: bool
) -> tuple[np.ndarray, np.ndarray] | str:
    """Patch of a loop: ((k, 3) new vertices in the projection plane, (t, 3) local faces), or
    the reason it cannot be triangulated.

    Local indices 0..L-1 are the loop vertices, L.. the new ones. ``existing`` (e, 2) holds
    sorted local pairs of loop vertices already joined by a mesh edge: the patch must not add
    that edge a second time (it would be shared by three faces), so such chords are split by a
    vertex at their middle and the polygon triangulated again. The returned faces are ordered
    so the patch's orientation agrees with the mesh around the loop.
    """
    import triangle

    L = points.shape[0]
    if L == 3:
        return np.zeros((0, 3)), np.array([[0, 2, 1]], dtype=np.int64)
    centre = points.mean(axis=0)
    taken = {(int(a), int(b)) for a, b in existing.tolist()}
    seg = np.stack([np.arange(L), (np.arange(L) + 1) % L], axis=1)
    opts = "pQY"
    if refine:
        loop_edges = np.linalg.norm(points - np.roll(points, -1, axis=0), axis=1)
        edge = float(loop_edges.mean())
        opts += f"q20a{np.sqrt(3.0) / 4.0 * edge * edge:.12g}"
    for frame in _plane_frames(points, ring_normal):
        xy = np.einsum("ij,kj->ik", points - centre, frame[:2], optimize=False)
        if not _is_simple_polygon(xy):
            continue
        extra = np.zeros((0, 2))
        for _ in range(_CHORD_RETRIES):
            out = triangle.triangulate({"vertices": np.vstack([xy, extra]), "segments": seg}, opts)
            verts = np.asarray(out.get("vertices", np.zeros((0, 2))))
            tris = np.asarray(out.get("triangles", np.zeros((0, 3))), dtype=np.int64)
            if verts.shape[0] < L or not np.allclose(verts[:L], xy) or tris.shape[0] == 0:
                break
            if tris.shape[0] != L - 2 + 2 * (verts.shape[0] - L):  # Euler count of a disc
                break
            clash = [c for c in _chords(tris, L).tolist() if tuple(c) in taken]
            if not clash:
                if _signed_area(xy) > 0:  # loop CCW in the plane: the patch runs it backwards
                    tris = tris[:, ::-1]
                inner = centre + verts[L:, :1] * frame[0] + verts[L:, 1:2] * frame[1]
                return inner, np.ascontiguousarray(tris)
            mids = np.array([(xy[a] + xy[b]) / 2.0 for a, b in clash])
            extra = np.vstack([verts[L:], mids])
    return "boundary is not a simple polygon in any tried projection plane"


def _min_area_triangulation(points: np.ndarray, existing: np.ndarray) -> np.ndarray | str:
    """Minimum-area triangulation of a 3D loop by dynamic programming (Barequet-Sharir / Liepa).

    O(L³) work (vectorised over the middle vertex), for loops that fold over in every
    projection. Chords in ``existing`` (already mesh edges) are forbidden. Returns (L-2, 3)
    local faces oriented against the loop, or the reason it failed.
    """
    L = points.shape[0]
    if L > _MIN_AREA_MAX_EDGES:
        return (
            f"boundary is not a simple polygon in any projection plane, and {L} edges are too "
            f"many for the minimum-area fallback (at most {_MIN_AREA_MAX_EDGES})"
        )
    forbidden = np.zeros((L, L), dtype=bool)
    if existing.size:
        forbidden[existing[:, 0], existing[:, 1]] = True
    cost = np.full((L, L), np.inf)
    best = np.zeros((L, L), dtype=np.int64)
    idx = np.arange(L - 1)
    cost[idx, idx + 1] = 0.0
    for gap in range(2, L):
        for i in range(L - gap):
            k = i + gap
            if forbidden[i, k] and not (i == 0 and k == L - 1):
                continue
            m = np.arange(i + 1, k)
            area = 0.5 * np.linalg.norm(
                np.cross(points[m] - points[i], points[k] - points[i]), axis=1
            )
            total = cost[i, m] + cost[m, k] + area
            j = int(np.argmin(total))
            cost[i, k], best[i, k] = total[j], m[j]
    if not np.isfinite(cost[0, L - 1]):
        return "no triangulation of the loop avoids the mesh's existing edges"
    tris: list[tuple[int, int, int]] = []
    stack = [(0, L - 1)]
    while stack:
        i, k = stack.pop()
        if k - i < 2:
            continue
        mid = int(best[i, k])
        tris.append((k, mid, i))  # reversed: the loop runs i -> mid -> k along the mesh's faces
        stack += [(i, mid), (mid, k)]
    return np.asarray(tris, dtype=np.int64)


def _uniform_laplacian(faces: np.ndarray, n: int) -> sp.csr_matrix:
    adj = vertex_adjacency(faces, n)
    deg = np.asarray(adj.sum(axis=1)).ravel()
    inv = np.divide(1.0, deg, out=np.zeros_like(deg), where=deg > 0)
    lap: sp.csr_matrix = (sp.identity(n, format="csr") - sp.diags(inv) @ adj).tocsr()
    return lap


def _fair_patch(
    vertices: np.ndarray, around: np.ndarray, loop: np.ndarray, inner: np.ndarray, local: np.ndarray
) -> np.ndarray:
    """Inner patch positions (k, 3) minimising the uniform bi-Laplacian energy.

    The loop and the ring of original vertices around it stay fixed; ``around`` (a, 3) are the
    original faces touching the loop; ``local`` indexes the loop (0..L-1) and the inner vertices
    (L..).
    """
    ids, inverse = np.unique(np.concatenate([around.ravel(), loop]), return_inverse=True)
    n0, n_new = ids.size, inner.shape[0]
    to_local = np.concatenate([inverse[around.size :], np.arange(n0, n0 + n_new)])
    all_faces = np.concatenate([inverse[: around.size].reshape(-1, 3), to_local[local]])
    lap = _uniform_laplacian(all_faces, n0 + n_new)
    free = np.arange(n0, n0 + n_new)
    bilap = (lap[free] @ lap).tocsc()
    rhs = -(bilap[:, :n0] @ vertices[ids])
    solved = spsolve(bilap[:, free].tocsc(), rhs)
    return np.asarray(solved, dtype=np.float64).reshape(n_new, 3)


def _harmonic_weights(patch_local: np.ndarray, n_loop: int, n_new: int) -> np.ndarray:
    """(n_new, n_loop) weights of loop values giving the new vertices harmonic values."""
    lap = _uniform_laplacian(patch_local, n_loop + n_new)
    free = np.arange(n_loop, n_loop + n_new)
    a = lap[free][:, free].tocsc()
    b = -lap[free][:, :n_loop].toarray()
    w = np.asarray(spsolve(a, b)).reshape(n_new, n_loop)
    return w


def _extend(values: np.ndarray, blocks: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """Append interpolated rows for every patch: blocks of (loop ids, weights)."""
    rows = [values]
    for loop, w in blocks:
        flat = values[loop].reshape(loop.size, -1).astype(np.float64)
        new = (w @ flat).reshape((w.shape[0], *values.shape[1:]))
        if np.issubdtype(values.dtype, np.integer):
            info = np.iinfo(values.dtype)
            new = np.clip(np.round(new), info.min, info.max)
        elif values.dtype == np.bool_:
            new = new >= 0.5
        rows.append(new.astype(values.dtype))
    return np.concatenate(rows)


def _incidence(faces: np.ndarray, n: int) -> sp.csr_matrix:
    """(n, m) vertex-face incidence."""
    m = faces.shape[0]
    rows = faces.ravel()
    cols = np.repeat(np.arange(m), 3)
    inc: sp.csr_matrix = sp.coo_matrix((np.ones(rows.size), (rows, cols)), shape=(n, m)).tocsr()
    return inc


def _faces_around(incidence: sp.csr_matrix, loop: np.ndarray) -> np.ndarray:
    """Indices of the faces touching a loop vertex."""
    return np.unique(incidence[loop].indices)


def _loop_normal(vertices: np.ndarray, around: np.ndarray) -> np.ndarray:
    tri = vertices[around]
    return np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]).sum(axis=0)


def fill_holes(
    mesh: Mesh,
    *,
    max_hole_edges: int | None = None,
    max_hole_diameter: float | None = None,
    keep_outer_border: bool = True,
    refine: bool = True,
    fair: bool = True,
) -> tuple[Mesh, HoleFillReport]:
    """Close the holes of ``mesh`` up to a size limit and report every boundary loop.

    Args:
        mesh: edge-manifold triangle mesh; vertices (n, 3) float64 in the mesh unit.
        max_hole_edges: fill only loops with at most this many edges (None: no limit).
        max_hole_diameter: fill only loops whose diameter is at most this, mesh unit
            (None: no limit).
        keep_outer_border: take the longest loop of every connected component as its outer
            border (an open scan's outline) and leave it open. Set False for closed objects
            with punched holes, where every loop is a hole.
        refine: insert vertices inside the patch (triangle quality refinement at the loop's
            mean edge length); False gives a patch of only the loop's vertices.
        fair: move the inner patch vertices to minimise the bi-Laplacian energy (curved patch);
            False leaves them in the projection plane.

    Returns:
        (mesh, report): a new Mesh with the patches appended (vertices and faces after the
        original ones) and a :class:`HoleFillReport` of all loops, longest first.

    Raises:
        ValidationError: an empty mesh or bad limits.
        DegenerateGeometryError: edges shared by more than two faces (non-manifold input).
    """
    require_edit_mesh(mesh.faces, operation="fill_holes")
    if max_hole_edges is not None and (int(max_hole_edges) != max_hole_edges or max_hole_edges < 3):
        raise ValidationError(f"`max_hole_edges` must be an integer >= 3, got {max_hole_edges!r}")
    if max_hole_diameter is not None:
        max_hole_diameter = check_positive(max_hole_diameter, "max_hole_diameter")
    vertices = np.asarray(mesh.vertices)
    faces = np.asarray(mesh.faces)
    loops = boundary_loops(faces)
    borders: set[int] = set()
    adjacency = vertex_adjacency(faces, mesh.n_vertices)
    incidence = _incidence(faces, mesh.n_vertices)
    if keep_outer_border and loops:
        _, labels = connected_components(adjacency, directed=False)
        best: dict[int, tuple[float, int]] = {}
        for k, loop in enumerate(loops):
            length = float(
                np.linalg.norm(vertices[loop] - vertices[np.roll(loop, -1)], axis=1).sum()
            )
            comp = int(labels[loop[0]])
            if comp not in best or length > best[comp][0]:
                best[comp] = (length, k)
        for comp, (_, k) in best.items():
            part = vertices[labels == comp]
            extent = float(np.linalg.norm(part.max(axis=0) - part.min(axis=0)))
            if _diameter(vertices[loops[k]]) >= _BORDER_EXTENT * extent:
                borders.add(k)

    new_points: list[np.ndarray] = []
    new_faces: list[np.ndarray] = []
    blocks: list[tuple[np.ndarray, np.ndarray]] = []
    holes: list[Hole] = []
    n_next = mesh.n_vertices
    for k, loop in enumerate(loops):
        pts = vertices[loop]
        perimeter = float(np.linalg.norm(pts - np.roll(pts, -1, axis=0), axis=1).sum())
        diameter = _diameter(pts)
        info: dict[str, Any] = {
            "loop": loop,
            "n_edges": int(loop.size),
            "perimeter": perimeter,
            "diameter": diameter,
            "is_border": k in borders,
        }
        if k in borders:
            holes.append(Hole(**info, filled=False, reason="outer border of its component"))
            continue
        if max_hole_edges is not None and loop.size > max_hole_edges:
            reason = f"{loop.size} edges > max_hole_edges {max_hole_edges}"
            holes.append(Hole(**info, filled=False, reason=reason))
            continue
        if max_hole_diameter is not None and diameter > max_hole_diameter:
            reason = f"diameter {diameter:.6g} > max_hole_diameter {max_hole_diameter:.6g}"
            holes.append(Hole(**info, filled=False, reason=reason))
            continue
        sub = adjacency[loop][:, loop].tocoo()
        existing = np.stack([sub.row, sub.col], axis=1)
        existing = existing[existing[:, 0] < existing[:, 1]]
        around = faces[_faces_around(incidence, loop)]
        patch = _triangulate_loop(pts, _loop_normal(vertices, around), existing, refine=refine)
        method = "cdt"
        if isinstance(patch, str):
            fallback = _min_area_triangulation(pts, existing)
            if isinstance(fallback, str):
                holes.append(Hole(**info, filled=False, reason=fallback))
                continue
            patch, method = (np.zeros((0, 3)), fallback), "min-area"
        inner, local = patch
        n_new = inner.shape[0]
        if n_new and fair:
            inner = _fair_patch(vertices, around, loop, inner, local)
        patch_faces = np.concatenate([loop, np.arange(n_next, n_next + n_new)])[local]
        if n_new:
            blocks.append((loop, _harmonic_weights(local, loop.size, n_new)))
        new_points.append(inner)
        new_faces.append(patch_faces)
        n_next += n_new
        n_faces = int(local.shape[0])
        holes.append(
            Hole(
                **info,
                filled=True,
                reason="filled",
                n_new_vertices=n_new,
                n_new_faces=n_faces,
                method=method,
            )
        )
    report = HoleFillReport(tuple(holes))
    if not new_faces:
        return mesh.replace(), report
    return _assemble(mesh, new_points, new_faces, blocks), report


def _assemble(
    mesh: Mesh,
    new_points: list[np.ndarray],
    new_faces: list[np.ndarray],
    blocks: list[tuple[np.ndarray, np.ndarray]],
) -> Mesh:
    """The input mesh plus the patches, with per-vertex data interpolated onto new vertices."""
    vertices = np.concatenate([mesh.vertices, *new_points])
    faces = np.concatenate([mesh.faces, *new_faces])
    n_added = faces.shape[0] - mesh.n_faces
    colors = None if mesh.vertex_colors is None else _extend(mesh.vertex_colors, blocks)
    normals = None
    if mesh.vertex_normals is not None:
        fresh = Mesh(vertices, faces).computed_vertex_normals()
        normals = np.concatenate([mesh.vertex_normals, fresh[mesh.n_vertices :]])
    uvs = None
    if mesh.uvs is not None:
        uvs = np.concatenate([mesh.uvs, np.zeros((n_added, 3, 2))])
    face_attributes = {
        name: np.concatenate([arr, np.zeros((n_added, *arr.shape[1:]), arr.dtype)])
        for name, arr in mesh.face_attributes.items()
    }
    vertex_attributes = {
        name: _extend(np.asarray(arr), blocks) for name, arr in mesh.vertex_attributes.items()
    }
    return mesh.replace(
        vertices=vertices,
        faces=faces,
        vertex_colors=colors,
        vertex_normals=normals,
        uvs=uvs,
        vertex_attributes=vertex_attributes,
        face_attributes=face_attributes,
    )
