"""Two-step adaptive meshing by deviation error (seed 000, section 3, "meshing in 2 steps").

1. A rough mesh with regular triangles: :func:`meshwright.surface.resample.resample_local` at
   ``initial_spacing`` (larger triangles reduce more noise, the seed says, but lose detail).
2. Refinement with variable triangle size by the deviation error criterion: every cloud
   point's deviation from the mesh is measured; in every triangle that has points deviating
   more than ``max_deviation``, the worst point is inserted as a vertex, and the vertices are
   re-triangulated (2D Delaunay in the projection plane, by the ``triangle`` library). This
   repeats until the largest deviation is at most ``max_deviation`` (converged) or
   ``max_iterations`` is reached. Flat zones keep their large rough triangles; detail gets
   dense triangles.

Deviation error: the height of the point above the mesh along the projection normal (a
vertical ray cast by Open3D's ``RaycastingScene``, which also names the triangle hit). This is
at least the orthogonal distance, so a converged mesh is within ``max_deviation`` of every point
in the orthogonal sense too. Points outside the mesh footprint use their orthogonal distance to
the closest triangle (``compute_closest_points``) and are inserted the same way, which grows the
footprint to the whole cloud.

Delaunay fills the convex hull of the vertices; with ``drop_empty`` (default) long triangles
far from every point (over gaps and concave bays of the footprint) are removed at the end, and
the deviations are measured once more on what is left.

Inserted vertices are original points (the seed's "fine details are preserved"): set
``max_deviation`` above the noise level (about 3 sigma) or denoise first, else the refinement
inserts the noise. Hand-written: the insertion loop (a few lines of numpy around the libraries).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from meshwright.core.checks import check_positive
from meshwright.core.errors import ValidationError
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.surface.resample import (
    cloud_points,
    cloud_unit,
    mean_colors,
    projection_frame,
    resample_local,
)


@dataclass(frozen=True)
class AdaptiveIteration:
    """One pass of the refinement (iteration 0 is the rough mesh).

    Attributes:
        iteration: pass number. n_vertices, n_faces: mesh size when the deviations were measured.
        max_deviation: largest absolute deviation of any point, cloud unit.
        rms_deviation: RMS deviation of all points, cloud unit.
        n_above: points deviating more than the threshold. n_inserted: vertices then added.
    """

    iteration: int
    n_vertices: int
    n_faces: int
    max_deviation: float
    rms_deviation: float
    n_above: int
    n_inserted: int


@dataclass(frozen=True)
class AdaptiveStats:
    """What :func:`adaptive_mesh` did.

    Attributes:
        iterations: per-pass figures, the rough mesh first.
        converged: the final mesh is within ``threshold`` of every point.
        max_deviation, rms_deviation: of all points against the final mesh, cloud unit.
        n_points, n_vertices, n_faces: cloud and final mesh sizes.
        n_rough_faces: triangles of the rough regular mesh (step 1).
        n_dropped: long empty triangles removed at the end (``drop_empty``).
        threshold, initial_spacing: the options used, cloud unit. unit: the cloud's unit.
    """

    iterations: tuple[AdaptiveIteration, ...]
    converged: bool
    max_deviation: float
    rms_deviation: float
    n_points: int
    n_vertices: int
    n_faces: int
    n_rough_faces: int
    n_dropped: int
    threshold: float
    initial_spacing: float
    unit: str | None

    def as_metrics(self) -> dict[str, Any]:
        """Plain dict for ``metrics.json`` (lengths as quantities in the cloud unit)."""
        from meshwright.report.metrics import quantity

        unit = self.unit or ""
        return {
            "converged": self.converged,
            "max_deviation": quantity(self.max_deviation, unit),
            "rms_deviation": quantity(self.rms_deviation, unit),
            "threshold": quantity(self.threshold, unit),
            "initial_spacing": quantity(self.initial_spacing, unit),
            "n_points": self.n_points,
            "n_vertices": self.n_vertices,
            "n_faces": self.n_faces,
            "n_rough_faces": self.n_rough_faces,
            "n_dropped": self.n_dropped,
            "n_iterations": len(self.iterations) - 1,
            "iterations": [
                {
                    "iteration": it.iteration,
                    "n_faces": it.n_faces,
                    "max_deviation": it.max_deviation,
                    "n_above": it.n_above,
                    "n_inserted": it.n_inserted,
                }
                for it in self.iterations
            ],
        }


def _delaunay(uv: np.ndarray) -> np.ndarray:
    """(m, 3) int64 counter-clockwise Delaunay triangles of (k, 2) points (``triangle``)."""
    import triangle

    return np.asarray(triangle.delaunay(np.ascontiguousarray(uv)), dtype=np.int64).reshape(-1, 3)


def _deviations(
    vertices: np.ndarray, faces: np.ndarray, uvw: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Height of each point above the 2.5D mesh and the triangle it falls in.

    Args:
        vertices: (k, 3) float64 local (u, v, w); faces: (m, 3) int64; uvw: (n, 3) float64.

    Returns:
        deviations (n,) float64 (signed height along +w; for points off the footprint the
        orthogonal distance) and triangle ids (n,) int64.
    """
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(vertices.astype(np.float32)), o3d.core.Tensor(faces.astype(np.uint32))
    )
    # rays start just above everything: short rays keep float32 hit distances precise
    span = max(float(np.ptp(uvw[:, c])) for c in range(3))
    top = float(max(vertices[:, 2].max(), uvw[:, 2].max())) + 0.01 * span
    rays = np.zeros((len(uvw), 6), dtype=np.float32)
    rays[:, :2] = uvw[:, :2]
    rays[:, 2] = top
    rays[:, 5] = -1.0
    hit = scene.cast_rays(o3d.core.Tensor(rays))
    t_hit = hit["t_hit"].numpy().astype(np.float64)
    tri = hit["primitive_ids"].numpy().astype(np.int64)
    dev = uvw[:, 2] - (top - t_hit)
    miss = ~np.isfinite(t_hit)
    if miss.any():
        query = o3d.core.Tensor(uvw[miss].astype(np.float32))
        closest = scene.compute_closest_points(query)
        gap = closest["points"].numpy().astype(np.float64) - uvw[miss]
        dev[miss] = np.linalg.norm(gap, axis=1)
        tri[miss] = closest["primitive_ids"].numpy().astype(np.int64)
    return dev, tri


def _insert(
    vertices: np.ndarray, source: np.ndarray, uvw: np.ndarray, new: np.ndarray
) -> tuple[np.ndarray, np.ndarray, int]:
    """Add cloud points ``new`` as vertices; one at the very (u, v) of a rough-mesh node
    replaces that node (triangle would drop the duplicate), one on a cloud vertex is skipped.

    Returns the new vertices (k', 3), sources (k',) and the count of points that went in.
    """
    dist, nearest = cKDTree(vertices[:, :2]).query(uvw[new, :2])
    same = dist == 0.0
    replace = same & (source[nearest] < 0)
    vertices, source = vertices.copy(), source.copy()
    vertices[nearest[replace]] = uvw[new[replace]]
    source[nearest[replace]] = new[replace]
    fresh = new[~same]
    _, unique_at = np.unique(uvw[fresh, :2], axis=0, return_index=True)
    fresh = fresh[np.sort(unique_at)]
    vertices = np.concatenate([vertices, uvw[fresh]])
    source = np.concatenate([source, fresh])
    return vertices, source, int(replace.sum()) + len(fresh)


def adaptive_mesh(
    cloud: PointCloud | Mesh | Any,
    *,
    max_deviation: float,
    initial_spacing: float | None = None,
    plane: str | Any = "fit",
    max_iterations: int = 30,
    radius: float | None = None,
    min_points: int = 6,
    drop_empty: bool = True,
) -> tuple[Mesh, AdaptiveStats]:
    """Rough regular mesh, then refinement where the cloud deviates more than a threshold.

    Args:
        cloud: ``PointCloud`` (or ``Mesh`` vertices, or (n, 3) float64 array), n >= 3, any
            length unit (called "cloud unit" below).
        max_deviation: deviation error threshold, cloud unit, > 0.
        initial_spacing: spacing of the rough regular mesh, cloud unit (default: the larger
            extent of the cloud in the projection plane / 16).
        plane: projection plane: ``"fit"`` (least-squares plane), ``"xy"``, or a (3,) normal.
        max_iterations: most refinement passes.
        radius: neighbourhood radius of the rough mesh's node fits (default
            ``initial_spacing``), cloud unit.
        min_points: fewest neighbours a rough-mesh node needs.
        drop_empty: after refinement, drop triangles whose longest edge exceeds 1.5
            ``initial_spacing`` and whose centroid is farther than ``initial_spacing / 2``
            from every point (Delaunay bridges gaps and concave bays of the footprint with
            such triangles).

    Returns:
        the mesh (vertices (k, 3) float64 in the cloud's frame and unit, faces (m, 3) int64,
        vertex attribute ``source_index`` (k,) int64: the cloud point a vertex is, -1 for
        rough-mesh nodes; vertex colours (k, 3) uint8 if the cloud has them: the point's own,
        or for rough nodes the mean within ``radius``) and :class:`AdaptiveStats` with
        per-pass figures.

    Raises:
        TooFewPointsError: n < 3. DegenerateGeometryError: collinear or identical points.
        ValidationError: bad options.

    Example:
        >>> rng = np.random.default_rng(0)
        >>> xy = rng.uniform(0, 10, (3000, 2))
        >>> z = np.exp(-((xy - 5) ** 2).sum(axis=1))
        >>> mesh, stats = adaptive_mesh(np.column_stack([xy, z]), max_deviation=0.01)
        >>> stats.converged, bool(stats.max_deviation <= 0.01)
        (True, True)
    """
    pts = cloud_points(cloud)
    threshold = check_positive(max_deviation, "max_deviation")
    if int(max_iterations) < 0:
        raise ValidationError(f"`max_iterations` must be >= 0, got {max_iterations}")
    frame = projection_frame(pts, plane)
    uvw = frame.to_local(pts)
    if initial_spacing is None:
        extent = float(max(np.ptp(uvw[:, 0]), np.ptp(uvw[:, 1])))
        spacing = extent / 16.0
    else:
        spacing = check_positive(initial_spacing, "initial_spacing")
    fit_radius = spacing if radius is None else check_positive(radius, "radius")
    rough = resample_local(uvw, spacing=spacing, radius=fit_radius, min_points=int(min_points))
    vertices = np.asarray(rough.vertices)
    source = np.full(len(vertices), -1, dtype=np.int64)
    faces = np.asarray(rough.faces)
    eligible = np.ones(len(pts), dtype=bool)
    history: list[AdaptiveIteration] = []
    converged = False
    for iteration in range(int(max_iterations) + 1):
        dev, tri = _deviations(vertices, faces, uvw)
        dev[source[source >= 0]] = 0.0
        absdev = np.abs(dev)
        above = absdev > threshold
        n_above = int(above.sum())
        cand = np.flatnonzero(above & eligible)
        record = AdaptiveIteration(
            iteration, len(vertices), len(faces), float(absdev.max()), _rms(dev), n_above, 0
        )
        if n_above == 0:
            converged = True
        if converged or len(cand) == 0 or iteration == int(max_iterations):
            history.append(record)
            break
        order = cand[np.lexsort((-absdev[cand], tri[cand]))]
        _, first = np.unique(tri[order], return_index=True)
        new = order[first]
        eligible[new] = False
        vertices, source, n_added = _insert(vertices, source, uvw, new)
        faces = _delaunay(vertices[:, :2])
        used = np.zeros(len(vertices), dtype=bool)
        used[faces.ravel()] = True
        if not used.all():  # duplicates in the plane: triangle ignores them, so do we
            remap = np.cumsum(used) - 1
            faces = remap[faces]
            vertices, source = vertices[used], source[used]
        history.append(
            AdaptiveIteration(
                iteration,
                record.n_vertices,
                record.n_faces,
                record.max_deviation,
                record.rms_deviation,
                n_above,
                n_added,
            )
        )
    n_dropped = 0
    if drop_empty:
        # Delaunay fills the convex hull: drop long triangles over gaps and concave bays
        corner = vertices[faces, :2]
        longest = np.linalg.norm(corner - np.roll(corner, 1, axis=1), axis=2).max(axis=1)
        gap, _ = cKDTree(uvw[:, :2]).query(corner.mean(axis=1))
        empty = (longest > 1.5 * spacing) & (gap > 0.5 * spacing)
        n_dropped = int(empty.sum())
        if n_dropped:
            faces = faces[~empty]
            used = np.zeros(len(vertices), dtype=bool)
            used[faces.ravel()] = True
            remap = np.cumsum(used) - 1
            faces = remap[faces]
            vertices, source = vertices[used], source[used]
    final_max, final_rms = history[-1].max_deviation, history[-1].rms_deviation
    if n_dropped:  # measure again: a point may have fallen in a dropped triangle's corner
        dev, _ = _deviations(vertices, faces, uvw)
        dev[source[source >= 0]] = 0.0
        final_max, final_rms = float(np.abs(dev).max()), _rms(dev)
        converged = converged and final_max <= threshold
    world = frame.to_world(vertices)
    inserted = source >= 0
    world[inserted] = pts[source[inserted]]  # exact original coordinates
    colors = None
    if isinstance(cloud, PointCloud) and cloud.colors is not None:
        colors = mean_colors(uvw[:, :2], cloud.colors, vertices[:, :2], fit_radius)
        colors[inserted] = cloud.colors[source[inserted]]
    mesh = Mesh(
        world,
        faces,
        vertex_colors=colors,
        vertex_attributes={"source_index": source},
        unit=cloud_unit(cloud),
        meta={"method": "adaptive", "max_deviation": threshold},
    )
    stats = AdaptiveStats(
        iterations=tuple(history),
        converged=converged,
        max_deviation=final_max,
        rms_deviation=final_rms,
        n_points=len(pts),
        n_vertices=mesh.n_vertices,
        n_faces=mesh.n_faces,
        n_rough_faces=len(rough.faces),
        n_dropped=n_dropped,
        threshold=threshold,
        initial_spacing=spacing,
        unit=cloud_unit(cloud),
    )
    return mesh, stats


def _rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(values * values)))
