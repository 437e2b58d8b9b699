"""Mesh quality report: seed 003 Table II and eq. 14, topology checks and deviation.

Seed 003 (section II.C, Table II) lists six measures; each is implemented as the seed words it:

- **Minimum angle** and the *reliability* of eq. 14: ``1 - N(triangles whose smallest angle is
  below the threshold) / N(triangles)``, threshold pi/6 by default (configurable). Degenerate
  triangles have a smallest angle of 0 and count as unsatisfactory.
- **Area ratio**: largest over smallest triangle area (non-degenerate triangles).
- **Edge length ratio**: per triangle, longest over shortest edge; reported as its mean over
  the non-degenerate triangles (1 for an equilateral mesh) and percentiles.
- **Gaussian curvature**: angle deficit over the mixed Voronoi area (Meyer, Desbrun, Schroeder,
  Barr 2003, "Discrete differential-geometry operators for triangulated 2-manifolds"), at
  interior vertices; the total angle deficit of all vertices (boundary vertices: pi - angle sum)
  equals 2 pi chi by the discrete Gauss-Bonnet theorem, which the tests check.
- **Neighbouring triangle angle ratio**: for every edge shared by two triangles, the larger over
  the smaller of their minimum angles (1 when neighbours are alike).
- **Node quality**: per vertex, the fraction of its triangles that pass the minimum-angle test;
  a node is *poor* when fewer than half pass.

Topology (manifoldness, boundary loops, Euler characteristic) comes from
:mod:`meshwright.surface.topology`; connected components from ``scipy.sparse.csgraph``;
deviation against a reference from :mod:`meshwright.surface.deviation`. The per-triangle
measures above are vectorised numpy written here: no library computes seed 003's set (trimesh
and pymeshlab have pieces, each on its own mesh object, none the eq. 14 reliability or the
neighbour ratio).

**Holes.** A boundary loop is a hole unless it is the *outer border* of its connected
component: the component's longest loop, when the area it spans (the norm of the loop
polygon's vector area) is at least ``OUTER_BORDER_AREA_FRACTION`` of the component's surface
area. A scan patch (a disc) thus has an outer border and holes inside it; a closed surface with
punctures (a sphere with k holes, the bunny's base) has k holes and no outer border.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.sparse.csgraph import connected_components

from meshwright.core.errors import ValidationError
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.surface.deviation import DeviationReport, mesh_deviation
from meshwright.surface.topology import (
    boundary_loops,
    edge_face_counts,
    is_edge_manifold,
    non_manifold_vertices,
    vertex_adjacency,
)

#: Fraction of a component's area that its longest boundary loop must span to be its border.
OUTER_BORDER_AREA_FRACTION = 0.2
#: A triangle is degenerate when its area is below this times its longest edge squared.
DEGENERATE_RELATIVE_AREA = 1e-12
#: Percentiles of the minimum angle reported by ``min_angle_deg`` (plus the mean).
MIN_ANGLE_PERCENTILES = (0, 1, 5, 25, 50)


@dataclass(frozen=True)
class QualityReport:
    """Mesh quality measures (seed 003 Table II), topology and optional deviation.

    Lengths are in ``unit``, areas in unit², curvature in 1/unit², angles in degrees.

    Attributes:
        n_vertices, n_faces: counts of the input mesh.
        unit: the mesh's length unit (None if unknown).
        angle_threshold_deg: the eq. 14 threshold, degrees.
        reliability: eq. 14, fraction of triangles whose minimum angle >= the threshold.
        min_angle_deg: percentiles ``p0, p1, p5, p25, p50`` and ``mean`` of the per-triangle
            minimum angle.
        max_angle_deg: ``p50, p99, p100`` of the per-triangle maximum angle.
        area_ratio: largest / smallest non-degenerate triangle area (inf if none).
        area: ``min``, ``mean``, ``max`` triangle area, unit².
        edge_ratio: mean over non-degenerate triangles of longest / shortest edge.
        edge_ratio_stats: ``p50``, ``p95``, ``max`` of that ratio.
        edge_length: ``min``, ``mean``, ``max`` of the unique edge lengths, unit.
        gaussian_curvature: statistics at interior vertices (``count``, ``mean``, ``median``,
            ``p5``, ``p95``, ``abs_mean``) in 1/unit², and ``total_angle_deficit`` (radians).
        neighbor_angle_ratio: ``count``, ``mean``, ``p50``, ``p95``, ``max`` over interior edges.
        node_quality: ``mean``, ``min``, ``n_poor_nodes``, ``poor_fraction`` over the vertices
            used by faces.
        is_edge_manifold: no edge shared by more than two faces.
        is_manifold: edge-manifold and no non-manifold ("bow tie") vertex.
        is_closed: every edge shared by exactly two faces.
        n_non_manifold_edges, n_non_manifold_vertices, n_boundary_edges: counts.
        n_boundary_loops: closed boundary loops.
        n_holes: loops that are not a component's outer border (module docstring).
        hole_perimeters: perimeter of each hole, longest first, unit.
        n_duplicate_faces: faces whose vertex set repeats an earlier face.
        n_degenerate_faces: faces with a repeated index or (near) zero area.
        n_unreferenced_vertices: vertices used by no face.
        n_components: connected components of the faces.
        euler_characteristic: V - E + F over the referenced vertices.
        deviation: distances to the reference in both directions (``to_reference``: mesh ->
            reference, ``from_reference``: reference -> mesh), or None without one.
    """

    n_vertices: int
    n_faces: int
    unit: str | None
    angle_threshold_deg: float
    reliability: float
    min_angle_deg: Mapping[str, float]
    max_angle_deg: Mapping[str, float]
    area_ratio: float
    area: Mapping[str, float]
    edge_ratio: float
    edge_ratio_stats: Mapping[str, float]
    edge_length: Mapping[str, float]
    gaussian_curvature: Mapping[str, float]
    neighbor_angle_ratio: Mapping[str, float]
    node_quality: Mapping[str, float]
    is_edge_manifold: bool
    is_manifold: bool
    is_closed: bool
    n_non_manifold_edges: int
    n_non_manifold_vertices: int
    n_boundary_edges: int
    n_boundary_loops: int
    n_holes: int
    hole_perimeters: tuple[float, ...]
    n_duplicate_faces: int
    n_degenerate_faces: int
    n_unreferenced_vertices: int
    n_components: int
    euler_characteristic: int
    deviation: DeviationReport | None = field(default=None)

    def to_metrics(self) -> dict[str, Any]:
        """JSON-ready dict: every field, plus, when a reference was given, the deviation in
        both named directions as plain numbers in ``unit``: ``deviation_to_reference_rms`` /
        ``_mean`` / ``_max`` (mesh -> reference), ``deviation_from_reference_rms`` / ``_mean`` /
        ``_max`` (reference -> mesh) and ``deviation_hausdorff`` (the larger maximum)."""
        out: dict[str, Any] = {}
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            if name == "deviation":
                continue
            if isinstance(value, Mapping):
                value = dict(value)
            elif isinstance(value, tuple):
                value = list(value)
            out[name] = value
        if self.deviation is not None:
            out["deviation"] = self.deviation.to_metrics()
            out.update(self.deviation.flat_metrics("deviation"))
        return out


def corner_angles(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Interior angle at each corner of each triangle.

    Uses ``atan2(|u x w|, u . w)``, accurate for slivers (the law of cosines is not).

    Args:
        vertices: (n, 3) float64.
        faces: (m, 3) int64.

    Returns:
        (m, 3) float64 radians; column k is the angle at ``faces[:, k]``; 0 at a corner with
        a zero-length edge.
    """
    tri = vertices[faces]
    out = np.empty(faces.shape, dtype=np.float64)
    for k in range(3):
        u = tri[:, (k + 1) % 3] - tri[:, k]
        w = tri[:, (k + 2) % 3] - tri[:, k]
        cross = np.linalg.norm(np.cross(u, w), axis=1)
        dot = np.einsum("ij,ij->i", u, w)
        out[:, k] = np.arctan2(cross, dot)
    return out


def min_angle_reliability(mesh: Mesh, *, angle_threshold: float = math.pi / 6) -> float:
    """Seed 003 eq. 14: fraction of triangles whose smallest angle is >= ``angle_threshold``.

    Args:
        mesh: triangle mesh with at least one face.
        angle_threshold: radians, in (0, pi/3]; the seed uses pi/6.

    Returns:
        reliability in [0, 1].

    Example:
        >>> corners = np.array([[0.0, 0, 0], [1, 0, 0], [0.5, 3**0.5 / 2, 0]])
        >>> m = Mesh(corners, np.array([[0, 1, 2]]))
        >>> min_angle_reliability(m)
        1.0
    """
    _check_mesh(mesh)
    threshold = _check_threshold(angle_threshold)
    angles = corner_angles(mesh.vertices, mesh.faces).min(axis=1)
    return float(np.mean(angles >= threshold - 1e-12))


def _check_mesh(mesh: Any) -> None:
    if not isinstance(mesh, Mesh):
        raise ValidationError(f"`mesh` must be a Mesh, got {type(mesh).__name__}")
    if mesh.n_faces == 0:
        raise ValidationError(
            "`mesh` has no faces: quality measures need at least one triangle "
            "(is the file a point cloud?)"
        )


def _check_threshold(angle_threshold: float) -> float:
    try:
        t = float(angle_threshold)
    except (TypeError, ValueError):
        raise ValidationError(
            f"`angle_threshold` must be a number, got {angle_threshold!r}"
        ) from None
    if not math.isfinite(t) or t <= 0 or t > math.pi / 3 + 1e-12:
        raise ValidationError(
            f"`angle_threshold` must be in (0, pi/3] radians (0-60 degrees), got {t!r}"
        )
    return t


def _stats(values: np.ndarray, keys: Mapping[str, float]) -> dict[str, float]:
    if values.size == 0:
        return {k: math.nan for k in keys}
    return {k: float(np.percentile(values, q)) for k, q in keys.items()}


def _gaussian_curvature(
    vertices: np.ndarray,
    faces: np.ndarray,
    angles: np.ndarray,
    good: np.ndarray,
    boundary_vertex: np.ndarray,
    used: np.ndarray,
) -> dict[str, float]:
    """Angle deficit / mixed area (Meyer et al. 2003) over the non-degenerate faces."""
    n = vertices.shape[0]
    f = faces[good]
    ang = angles[good]
    angle_sum = np.zeros(n)
    for k in range(3):
        angle_sum += np.bincount(f[:, k], weights=ang[:, k], minlength=n)
    deficit = np.where(boundary_vertex, math.pi, 2 * math.pi) - angle_sum
    total = float(deficit[used].sum())
    # Mixed area: Voronoi for non-obtuse triangles, area/2 (obtuse corner) or /4 otherwise.
    tri = vertices[f]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    mixed = np.zeros(n)
    obtuse = ang > math.pi / 2
    any_obtuse = obtuse.any(axis=1)
    cot = 1.0 / np.tan(np.clip(ang, 1e-12, math.pi - 1e-12))
    for k in range(3):
        j, m = (k + 1) % 3, (k + 2) % 3
        e_kj = np.sum((tri[:, j] - tri[:, k]) ** 2, axis=1)
        e_km = np.sum((tri[:, m] - tri[:, k]) ** 2, axis=1)
        voronoi = (e_kj * cot[:, m] + e_km * cot[:, j]) / 8.0
        share = np.where(any_obtuse, np.where(obtuse[:, k], area / 2, area / 4), voronoi)
        mixed += np.bincount(f[:, k], weights=share, minlength=n)
    interior = used & ~boundary_vertex & (mixed > 0)
    curvature = deficit[interior] / mixed[interior]
    stats = _stats(curvature, {"p5": 5, "median": 50, "p95": 95})
    return {
        "count": float(curvature.size),
        "mean": float(curvature.mean()) if curvature.size else math.nan,
        "abs_mean": float(np.abs(curvature).mean()) if curvature.size else math.nan,
        **stats,
        "total_angle_deficit": total,
    }


def _neighbor_angle_ratio(faces: np.ndarray, min_angle: np.ndarray) -> dict[str, float]:
    """Larger / smaller minimum angle of the two triangles at each interior edge."""
    tail = faces.reshape(-1)
    head = faces[:, [1, 2, 0]].reshape(-1)
    lo, hi = np.minimum(tail, head), np.maximum(tail, head)
    keys = lo * np.int64(int(hi.max()) + 1) + hi
    order = np.argsort(keys, kind="stable")
    _, start, counts = np.unique(keys[order], return_index=True, return_counts=True)
    pair = start[counts == 2]
    a = min_angle[order[pair] // 3]
    b = min_angle[order[pair + 1] // 3]
    ok = np.minimum(a, b) > 0
    ratio = np.maximum(a, b)[ok] / np.minimum(a, b)[ok]
    if ratio.size == 0:
        return {"count": 0.0, "mean": math.nan, "p50": math.nan, "p95": math.nan, "max": math.nan}
    return {
        "count": float(ratio.size),
        "mean": float(ratio.mean()),
        "p50": float(np.percentile(ratio, 50)),
        "p95": float(np.percentile(ratio, 95)),
        "max": float(ratio.max()),
    }


def _holes(
    vertices: np.ndarray,
    faces: np.ndarray,
    loops: list[np.ndarray],
    labels: np.ndarray,
    face_area: np.ndarray,
) -> list[float]:
    """Perimeters of the loops that are holes (module docstring), longest first."""
    if not loops:
        return []
    n_labels = int(labels.max()) + 1
    component_area = np.bincount(labels[faces[:, 0]], weights=face_area, minlength=n_labels)
    perimeters: list[float] = []
    spans: list[float] = []
    for loop in loops:
        p = vertices[loop]
        q = np.roll(p, -1, axis=0)
        perimeters.append(float(np.linalg.norm(q - p, axis=1).sum()))
        c = p.mean(axis=0)
        spans.append(float(0.5 * np.linalg.norm(np.cross(p - c, q - c).sum(axis=0))))
    holes: list[float] = []
    by_component: dict[int, list[int]] = {}
    for i, loop in enumerate(loops):
        by_component.setdefault(int(labels[loop[0]]), []).append(i)
    for comp, members in by_component.items():
        longest = max(members, key=lambda i: perimeters[i])
        border = spans[longest] >= OUTER_BORDER_AREA_FRACTION * component_area[comp]
        holes.extend(perimeters[i] for i in members if not (border and i == longest))
    return sorted(holes, reverse=True)


def mesh_quality(
    mesh: Mesh,
    *,
    angle_threshold: float = math.pi / 6,
    reference: Mesh | PointCloud | None = None,
    deviation_bins: int = 20,
) -> QualityReport:
    """Quality report of a triangle mesh: seed 003 Table II, eq. 14, topology, deviation.

    Args:
        mesh: triangle mesh, vertices (n, 3) float64 in its unit, faces (m, 3) int64, m >= 1.
        angle_threshold: eq. 14 minimum-angle threshold, radians in (0, pi/3]; default pi/6.
        reference: optional ground-truth ``Mesh`` or ``PointCloud`` in the mesh's unit; adds
            :class:`~meshwright.surface.deviation.DeviationReport` distances.
        deviation_bins: histogram bins of the deviation.

    Returns:
        QualityReport (see its attributes for units).

    Raises:
        ValidationError: not a Mesh, no faces, a bad threshold, or a reference in another unit.

    Example:
        >>> corners = np.array([[0.0, 0, 0], [1, 0, 0], [0.5, 3**0.5 / 2, 0]])
        >>> m = Mesh(corners, np.array([[0, 1, 2]]))
        >>> q = mesh_quality(m)
        >>> q.reliability, q.n_boundary_loops, q.euler_characteristic
        (1.0, 1, 1)
    """
    _check_mesh(mesh)
    threshold = _check_threshold(angle_threshold)
    v = np.asarray(mesh.vertices)
    f = np.asarray(mesh.faces)
    n, m = v.shape[0], f.shape[0]

    angles = corner_angles(v, f)
    min_angle = angles.min(axis=1)
    tri = v[f]
    edge_len = np.stack([np.linalg.norm(tri[:, (k + 1) % 3] - tri[:, k], axis=1) for k in range(3)])
    longest, shortest = edge_len.max(axis=0), edge_len.min(axis=0)
    face_area = mesh.face_areas()
    repeated = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 0] == f[:, 2])
    degenerate = repeated | (face_area <= DEGENERATE_RELATIVE_AREA * longest**2)
    good = ~degenerate
    min_angle = np.where(degenerate, 0.0, min_angle)

    reliability = float(np.mean(min_angle >= threshold - 1e-12))
    min_deg = np.degrees(min_angle)
    min_stats = {f"p{q}": float(np.percentile(min_deg, q)) for q in MIN_ANGLE_PERCENTILES}
    min_stats["mean"] = float(min_deg.mean())
    max_deg = np.degrees(angles.max(axis=1))
    max_stats = {"p50": float(np.percentile(max_deg, 50)), "p99": float(np.percentile(max_deg, 99))}
    max_stats["p100"] = float(max_deg.max())

    good_area = face_area[good]
    area_ratio = float(good_area.max() / good_area.min()) if good_area.size else math.inf
    ratio = longest[good] / shortest[good]
    edge_ratio = float(ratio.mean()) if ratio.size else math.inf
    ratio_stats = _stats(ratio, {"p50": 50, "p95": 95, "max": 100})

    edges, counts = edge_face_counts(f)
    unique_len = np.linalg.norm(v[edges[:, 1]] - v[edges[:, 0]], axis=1)
    used = np.zeros(n, dtype=bool)
    used[f.ravel()] = True
    boundary_vertex = np.zeros(n, dtype=bool)
    boundary_vertex[edges[counts == 1].ravel()] = True

    passing = (min_angle >= threshold - 1e-12).astype(np.float64)
    n_incident = np.zeros(n)
    n_pass = np.zeros(n)
    for k in range(3):
        n_incident += np.bincount(f[:, k], minlength=n)
        n_pass += np.bincount(f[:, k], weights=passing, minlength=n)
    node_q = n_pass[used] / n_incident[used]

    _, labels = connected_components(vertex_adjacency(f, n), directed=False)
    labels = labels.astype(np.int64)
    n_components = int(np.unique(labels[used]).size)
    loops = boundary_loops(f)
    holes = _holes(v, f, loops, labels, face_area)
    nm_vertices = non_manifold_vertices(f)
    edge_manifold = is_edge_manifold(f)
    sorted_faces = np.sort(f, axis=1)
    n_unique_faces = int(np.unique(sorted_faces, axis=0).shape[0])

    deviation = None if reference is None else mesh_deviation(mesh, reference, bins=deviation_bins)
    return QualityReport(
        n_vertices=n,
        n_faces=m,
        unit=mesh.unit,
        angle_threshold_deg=round(math.degrees(threshold), 9),
        reliability=reliability,
        min_angle_deg=min_stats,
        max_angle_deg=max_stats,
        area_ratio=area_ratio,
        area={
            "min": float(face_area.min()),
            "mean": float(face_area.mean()),
            "max": float(face_area.max()),
        },
        edge_ratio=edge_ratio,
        edge_ratio_stats=ratio_stats,
        edge_length={
            "min": float(unique_len.min()),
            "mean": float(unique_len.mean()),
            "max": float(unique_len.max()),
        },
        gaussian_curvature=_gaussian_curvature(v, f, angles, good, boundary_vertex, used),
        neighbor_angle_ratio=_neighbor_angle_ratio(f, min_angle),
        node_quality={
            "mean": float(node_q.mean()),
            "min": float(node_q.min()),
            "n_poor_nodes": float(np.count_nonzero(node_q < 0.5)),
            "poor_fraction": float(np.mean(node_q < 0.5)),
        },
        is_edge_manifold=edge_manifold,
        is_manifold=edge_manifold and nm_vertices.size == 0,
        is_closed=bool(np.all(counts == 2)),
        n_non_manifold_edges=int(np.count_nonzero(counts > 2)),
        n_non_manifold_vertices=int(nm_vertices.size),
        n_boundary_edges=int(np.count_nonzero(counts == 1)),
        n_boundary_loops=len(loops),
        n_holes=len(holes),
        hole_perimeters=tuple(holes),
        n_duplicate_faces=m - n_unique_faces,
        n_degenerate_faces=int(np.count_nonzero(degenerate)),
        n_unreferenced_vertices=int(n - np.count_nonzero(used)),
        n_components=n_components,
        euler_characteristic=int(np.count_nonzero(used)) - int(edges.shape[0]) + m,
        deviation=deviation,
    )
