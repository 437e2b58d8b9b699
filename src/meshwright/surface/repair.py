"""Mesh repair: the fixes that make a triangle soup a clean, manifold mesh, each one counted.

:func:`repair_mesh` runs, in this order:

1. **merge duplicate vertices**: vertices at the same position (or within ``merge_distance``,
   clusters of a ``scipy`` KD-tree's pairs) become one, the lowest index keeping its position
   and attributes;
2. **degenerate faces**: faces with a repeated vertex, or of (near) zero area (area below
   ``1e-12`` times the longest edge squared, the criterion of
   :mod:`meshwright.surface.quality`), are removed;
3. **duplicate faces**: faces on the same three vertices as an earlier face (either
   orientation) are removed;
4. **non-manifold edges**: at an edge shared by more than two faces, the excess faces are
   removed. Two faces are kept per edge, preferring a pair that uses the edge in opposite
   directions (consistently oriented neighbours); the faces lying on the most non-manifold
   edges (internal sheets) go first, then those with the most border edges (dangling fins),
   then the smallest;
5. **non-manifold vertices**: a vertex whose faces form several fans that meet only at it (a
   "bow tie") is split into one vertex per fan (the copies keep its position and attributes),
   so the surface stays as it was, only unglued there. Steps 4 and 5 repeat until the mesh is
   manifold (removing faces can leave new bow ties);
6. **small components**: connected components with fewer than ``min_component_faces`` faces
   or less than ``min_component_area`` of the total area are removed;
7. **unreferenced vertices** are removed.

Per-vertex colours, normals and attributes follow their vertices; per-face attributes and UVs
follow their faces. The result passes :func:`meshwright.surface.quality.mesh_quality`'s
manifold check (edge-manifold, no bow-tie vertex). Holes are not filled (``mesh fill-holes``).

Hand-written on numpy and :mod:`meshwright.surface.topology` (the same edge / fan definitions
as the quality report, so that "repaired" means what the report checks); trimesh and
pymeshlab have equivalents of steps 1-3 and 7 but report no counts and carry no attributes,
and pymeshlab's non-manifold repair displaces or deletes vertices instead of splitting them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from meshwright.core.errors import DegenerateGeometryError, ValidationError
from meshwright.core.mesh import Mesh
from meshwright.surface.topology import (
    corner_fans,
    edge_face_counts,
    edge_groups,
    non_manifold_vertices,
)

#: A triangle is degenerate when its area is below this times its longest edge squared
#: (the same criterion as :data:`meshwright.surface.quality.DEGENERATE_RELATIVE_AREA`).
DEGENERATE_RELATIVE_AREA = 1e-12
_MAX_PASSES = 8


@dataclass(frozen=True)
class RepairResult:
    """A repaired mesh and what each fix changed.

    Attributes:
        mesh: the repaired mesh.
        counts: per fix, how many elements it changed: ``merged_vertices`` (vertices merged
            into another), ``degenerate_faces``, ``duplicate_faces``, ``non_manifold_edges``
            (edges found shared by more than two faces), ``non_manifold_edge_faces`` (faces
            removed to fix them), ``non_manifold_vertices`` (bow-tie vertices split),
            ``split_vertices_added`` (vertex copies made), ``small_components`` and
            ``small_component_faces`` (removed), ``unreferenced_vertices`` (removed).
        passes: rounds of the non-manifold repair (steps 4-5) run.
        n_vertices_before, n_faces_before, n_vertices_after, n_faces_after: sizes.
        is_manifold: the result is edge-manifold with no non-manifold vertex.
    """

    mesh: Mesh
    counts: dict[str, int] = field(default_factory=dict)
    passes: int = 0
    n_vertices_before: int = 0
    n_faces_before: int = 0
    n_vertices_after: int = 0
    n_faces_after: int = 0
    is_manifold: bool = True

    def to_metrics(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return {
            "unit": self.mesh.unit,
            "n_vertices_before": self.n_vertices_before,
            "n_faces_before": self.n_faces_before,
            "n_vertices_after": self.n_vertices_after,
            "n_faces_after": self.n_faces_after,
            "fixes": dict(self.counts),
            "passes": self.passes,
            "is_manifold": self.is_manifold,
        }


# -- index bookkeeping -------------------------------------------------------------------------
def _take_vertices(mesh: Mesh, index: np.ndarray, faces: np.ndarray) -> Mesh:
    """A mesh whose vertex i is ``mesh``'s vertex ``index[i]`` (with its colours, normals and
    attributes) and whose faces are ``faces`` (indices into the new vertices)."""
    return mesh.replace(
        vertices=mesh.vertices[index],
        faces=faces,
        vertex_colors=None if mesh.vertex_colors is None else mesh.vertex_colors[index],
        vertex_normals=None if mesh.vertex_normals is None else mesh.vertex_normals[index],
        vertex_attributes={k: np.asarray(v)[index] for k, v in mesh.vertex_attributes.items()},
    )


def _keep_faces(mesh: Mesh, keep: np.ndarray) -> Mesh:
    """``mesh`` with only the faces where ``keep`` (m,) bool is True (vertices unchanged)."""
    if keep.all():
        return mesh
    return mesh.replace(
        faces=mesh.faces[keep],
        uvs=None if mesh.uvs is None else mesh.uvs[keep],
        face_attributes={k: np.asarray(v)[keep] for k, v in mesh.face_attributes.items()},
    )


# -- the fixes -------------------------------------------------------------------------------------
def merge_vertices(mesh: Mesh, distance: float = 0.0) -> tuple[Mesh, int]:
    """Merge vertices at the same position (``distance`` 0) or within ``distance`` (mesh unit,
    transitively: chains closer than ``distance`` link up) into their lowest index.

    Returns:
        the mesh (unreferenced vertices kept, faces re-indexed) and the number of vertices
        merged away.
    """
    v = mesh.vertices
    n = len(v)
    if n < 2:
        return mesh, 0
    if distance > 0:
        pairs = cKDTree(v).query_pairs(float(distance), output_type="ndarray")
        if len(pairs) == 0:
            return mesh, 0
        graph = sp.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
        _, label = connected_components(graph, directed=False)
    else:
        _, label = np.unique(v, axis=0, return_inverse=True)
        label = label.reshape(-1)
    # representative of each group: its lowest index
    rep = np.full(int(label.max()) + 1, n, dtype=np.int64)
    np.minimum.at(rep, label, np.arange(n))
    target = rep[label]
    merged = int(np.count_nonzero(target != np.arange(n)))
    if not merged:
        return mesh, 0
    return mesh.replace(faces=target[mesh.faces]), merged


def degenerate_faces(mesh: Mesh) -> np.ndarray:
    """(m,) bool: faces with a repeated vertex or of (near) zero area."""
    f = mesh.faces
    repeated = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 0] == f[:, 2])
    tri = mesh.vertices[f]
    longest = np.max(
        [np.sum((tri[:, (k + 1) % 3] - tri[:, k]) ** 2, axis=1) for k in range(3)], axis=0
    )
    return np.asarray(repeated | (mesh.face_areas() <= DEGENERATE_RELATIVE_AREA * longest))


def duplicate_faces(faces: np.ndarray) -> np.ndarray:
    """(m,) bool: faces on the same vertex set as an earlier face (either orientation)."""
    if len(faces) == 0:
        return np.zeros(0, dtype=bool)
    key = np.sort(faces, axis=1)
    _, first = np.unique(key, axis=0, return_index=True)
    dup = np.ones(len(faces), dtype=bool)
    dup[first] = False
    return dup


def _non_manifold_edge_faces(mesh: Mesh) -> tuple[np.ndarray, int]:
    """(m,) bool faces to remove so that no edge has more than two faces, and the number of
    non-manifold edges found."""
    m = mesh.n_faces
    g = edge_groups(mesh.faces)
    tail, head, order, start, count = g.tail, g.head, g.order, g.start, g.count
    bad = np.flatnonzero(count > 2)
    remove = np.zeros(m, dtype=bool)
    if bad.size == 0:
        return remove, 0
    half_face = np.arange(3 * m) // 3
    # how many non-manifold edges each face lies on, and how many border edges it has
    on_bad = np.zeros(m, dtype=np.int64)
    for b in bad:
        np.add.at(on_bad, half_face[order[start[b] : start[b] + count[b]]], 1)
    edge_count = np.empty(3 * m, dtype=np.int64)
    edge_count[order] = np.repeat(count, count)
    on_border = np.bincount(half_face[edge_count == 1], minlength=m)
    area = mesh.face_areas()
    for b in bad:
        halves = order[start[b] : start[b] + count[b]]
        faces_here = half_face[halves]
        alive = ~remove[faces_here]
        halves, faces_here = halves[alive], faces_here[alive]
        if len(faces_here) <= 2:
            continue
        forward = tail[halves] <= head[halves]  # uses the edge as lo -> hi
        # rank: faces on fewer bad edges first, then those with fewer border edges (a fin
        # dangles), then larger ones
        rank = np.lexsort((-area[faces_here], on_border[faces_here], on_bad[faces_here]))
        first = rank[0]
        partner = [i for i in rank[1:] if forward[i] != forward[first]]
        second = partner[0] if partner else rank[1]
        keep = {int(first), int(second)}
        for i in range(len(faces_here)):
            if i not in keep:
                remove[faces_here[i]] = True
    return remove, int(bad.size)


def split_non_manifold_vertices(mesh: Mesh) -> tuple[Mesh, int, int]:
    """Split every bow-tie vertex into one vertex per fan of faces around it.

    The mesh must be edge-manifold (run the non-manifold edge fix first). Corners are joined
    into fans across the manifold edges at the vertex
    (:func:`meshwright.surface.topology.corner_fans`, as in
    :func:`~meshwright.surface.topology.non_manifold_vertices`).

    Returns:
        the mesh, the number of vertices split and the number of vertex copies added.
    """
    f = mesh.faces
    bad = non_manifold_vertices(f)
    if bad.size == 0:
        return mesh, 0, 0
    fan = corner_fans(f)
    corner_vertex = f.reshape(-1)
    is_bad = np.zeros(mesh.n_vertices, dtype=bool)
    is_bad[bad] = True
    corners = np.flatnonzero(is_bad[corner_vertex])
    # one (vertex, fan) pair per new vertex; the first fan of each vertex keeps the index
    pairs, inverse = np.unique(
        np.stack([corner_vertex[corners], fan[corners]], axis=1), axis=0, return_inverse=True
    )
    inverse = inverse.reshape(-1)
    first = np.r_[True, pairs[1:, 0] != pairs[:-1, 0]]
    new_index = np.empty(len(pairs), dtype=np.int64)
    new_index[first] = pairs[first, 0]
    extra = np.flatnonzero(~first)
    new_index[extra] = mesh.n_vertices + np.arange(len(extra))
    flat = corner_vertex.copy()
    flat[corners] = new_index[inverse]
    index = np.concatenate([np.arange(mesh.n_vertices), pairs[extra, 0]])
    return _take_vertices(mesh, index, flat.reshape(-1, 3)), int(bad.size), len(extra)


def remove_small_components(
    mesh: Mesh, *, min_faces: int = 1, min_area: float = 0.0
) -> tuple[Mesh, int, int]:
    """Remove the edge-or-vertex-connected components with fewer than ``min_faces`` faces or
    less than ``min_area`` (share of the total area, 0-1).

    Returns:
        the mesh, the number of components removed and of faces removed.
    """
    f = mesh.faces
    if len(f) == 0 or (min_faces <= 1 and min_area <= 0):
        return mesh, 0, 0
    n = mesh.n_vertices
    rows = np.concatenate([f[:, 0], f[:, 1]])
    cols = np.concatenate([f[:, 1], f[:, 2]])
    graph = sp.coo_matrix((np.ones(rows.size, np.int8), (rows, cols)), shape=(n, n))
    _, label = connected_components(graph, directed=False)
    face_label = label[f[:, 0]]
    n_labels = int(label.max()) + 1
    faces_per = np.bincount(face_label, minlength=n_labels)
    area_per = np.bincount(face_label, weights=mesh.face_areas(), minlength=n_labels)
    total = float(area_per.sum())
    small = (faces_per < min_faces) | (
        (area_per < min_area * total) if total > 0 else np.zeros(n_labels, bool)
    )
    small &= faces_per > 0
    drop = small[face_label]
    return _keep_faces(mesh, ~drop), int(np.count_nonzero(small)), int(np.count_nonzero(drop))


def remove_unreferenced_vertices(mesh: Mesh) -> tuple[Mesh, int]:
    """Remove vertices used by no face; returns the mesh and how many were removed."""
    used = np.zeros(mesh.n_vertices, dtype=bool)
    used[mesh.faces.reshape(-1)] = True
    n_unused = int(mesh.n_vertices - np.count_nonzero(used))
    if not n_unused:
        return mesh, 0
    index = np.flatnonzero(used)
    remap = np.full(mesh.n_vertices, -1, dtype=np.int64)
    remap[index] = np.arange(len(index))
    return _take_vertices(mesh, index, remap[mesh.faces]), n_unused


def is_manifold(faces: np.ndarray) -> bool:
    """Edge-manifold and no non-manifold vertex (the quality report's ``is_manifold``)."""
    _, counts = edge_face_counts(faces)
    return bool(np.all(counts <= 2)) and non_manifold_vertices(faces).size == 0


def repair_mesh(
    mesh: Mesh,
    *,
    merge_distance: float = 0.0,
    min_component_faces: int = 1,
    min_component_area: float = 0.0,
) -> RepairResult:
    """Repair a triangle mesh (module docstring): merge duplicate vertices, remove degenerate
    and duplicate faces, fix non-manifold edges and vertices, drop small components and
    unreferenced vertices; count each fix.

    Args:
        mesh: the mesh; vertices (n, 3) float64 in its unit.
        merge_distance: vertices closer than this (mesh unit) are merged; 0 merges only
            vertices at exactly the same position.
        min_component_faces: components with fewer faces are removed (count; 1 keeps all).
        min_component_area: components with less than this share of the total area are
            removed (0-1; 0 keeps all).

    Returns:
        RepairResult; its mesh keeps unit and meta.

    Raises:
        ValidationError: not a mesh, no faces, or bad options.
        DegenerateGeometryError: nothing is left (every face was degenerate or removed).

    Example:
        >>> v = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 1, 0]])
        >>> r = repair_mesh(Mesh(v, np.array([[0, 1, 2], [0, 1, 3], [1, 2, 3]])))
        >>> r.counts["merged_vertices"], r.counts["duplicate_faces"], r.mesh.n_faces
        (1, 1, 1)
    """
    if not isinstance(mesh, Mesh):
        raise ValidationError(f"`mesh` must be a Mesh, got {type(mesh).__name__}")
    if mesh.n_faces == 0:
        raise ValidationError("`mesh` has no faces: nothing to repair")
    distance = float(merge_distance)
    if not np.isfinite(distance) or distance < 0:
        raise ValidationError(f"`merge_distance` must be a length >= 0, got {merge_distance!r}")
    if isinstance(min_component_faces, bool) or int(min_component_faces) < 1:
        raise ValidationError(
            f"`min_component_faces` must be an integer >= 1, got {min_component_faces!r}"
        )
    share = float(min_component_area)
    if not 0.0 <= share < 1.0:
        raise ValidationError(f"`min_component_area` must be in [0, 1), got {min_component_area!r}")
    counts: dict[str, int] = {}
    out, counts["merged_vertices"] = merge_vertices(mesh, distance)
    bad = degenerate_faces(out)
    counts["degenerate_faces"] = int(np.count_nonzero(bad))
    out = _keep_faces(out, ~bad)
    dup = duplicate_faces(out.faces)
    counts["duplicate_faces"] = int(np.count_nonzero(dup))
    out = _keep_faces(out, ~dup)
    for key in (
        "non_manifold_edges",
        "non_manifold_edge_faces",
        "non_manifold_vertices",
        "split_vertices_added",
    ):
        counts[key] = 0
    passes = 0
    while passes < _MAX_PASSES and out.n_faces and not is_manifold(out.faces):
        passes += 1
        remove, n_edges = _non_manifold_edge_faces(out)
        counts["non_manifold_edges"] += n_edges
        counts["non_manifold_edge_faces"] += int(np.count_nonzero(remove))
        out = _keep_faces(out, ~remove)
        out, n_split, n_added = split_non_manifold_vertices(out)
        counts["non_manifold_vertices"] += n_split
        counts["split_vertices_added"] += n_added
    out, counts["small_components"], counts["small_component_faces"] = remove_small_components(
        out, min_faces=int(min_component_faces), min_area=share
    )
    out, counts["unreferenced_vertices"] = remove_unreferenced_vertices(out)
    if out.n_faces == 0:
        raise DegenerateGeometryError(
            f"nothing is left after repair: {counts['degenerate_faces']} degenerate, "
            f"{counts['duplicate_faces']} duplicate and {counts['small_component_faces']} "
            "small-component faces were removed"
        )
    return RepairResult(
        mesh=out,
        counts=counts,
        passes=passes,
        n_vertices_before=mesh.n_vertices,
        n_faces_before=mesh.n_faces,
        n_vertices_after=out.n_vertices,
        n_faces_after=out.n_faces,
        is_manifold=is_manifold(out.faces),
    )
