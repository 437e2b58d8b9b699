"""Deviation of a mesh from a reference cloud or mesh: RMS, mean, max / Hausdorff, histogram.

Both directions are measured, because each one misses a different failure:

- **forward**, mesh -> reference: how far the mesh strays from the truth (bubbles, background
  sheets, over-smoothing show up here).
- **backward**, reference -> mesh: how much of the truth the mesh misses (holes, trimmed parts).

Point-to-surface distances come from :func:`meshwright.evaluate.distances.point_to_mesh_distances`
(Open3D's ``RaycastingScene``, exact closest points on the triangles); distances to a *cloud*
reference are nearest-neighbour distances from scipy's ``cKDTree``. Only the bookkeeping
(directions, Hausdorff, histogram) is written here.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from meshwright.core.errors import TooFewPointsError, ValidationError
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.evaluate.distances import distance_statistics, point_to_mesh_distances


@dataclass(frozen=True)
class DeviationReport:
    """Distances between a mesh and a reference, in the mesh's unit.

    Attributes:
        reference_kind: ``"mesh"`` or ``"cloud"``.
        unit: length unit of every distance (None if unknown).
        forward: statistics of mesh -> reference distances (``count``, ``mean``, ``rms``,
            ``median``, ``p95``, ``max``), from the mesh vertices (plus surface samples).
        backward: the same for reference -> mesh distances (reference vertices or points).
        primary: ``"forward"`` for a mesh reference, ``"backward"`` for a cloud reference: the
            direction measured exactly point-to-surface, which ``rms`` and ``mean`` report.
        rms, mean: of the primary direction.
        hausdorff: symmetric Hausdorff distance, max of both directions' maxima.
        histogram_edges: (bins + 1,) bin edges of the primary distances, from 0 to their max.
        histogram_counts: (bins,) number of primary distances in each bin.
    """

    reference_kind: str
    unit: str | None
    forward: Mapping[str, float]
    backward: Mapping[str, float]
    primary: str
    rms: float
    mean: float
    hausdorff: float
    histogram_edges: tuple[float, ...]
    histogram_counts: tuple[int, ...]

    @property
    def max(self) -> float:
        """The symmetric Hausdorff distance (same as ``hausdorff``)."""
        return self.hausdorff

    def to_metrics(self) -> dict[str, Any]:
        """JSON-ready dict (plain numbers in ``unit``, which is given as its own key)."""
        return {
            "reference_kind": self.reference_kind,
            "unit": self.unit,
            "primary": self.primary,
            "rms": self.rms,
            "mean": self.mean,
            "max": self.hausdorff,
            "hausdorff": self.hausdorff,
            "forward": dict(self.forward),
            "backward": dict(self.backward),
            "histogram": {
                "edges": list(self.histogram_edges),
                "counts": list(self.histogram_counts),
            },
        }


def sample_surface_points(mesh: Mesh, count: int, *, seed: int = 0) -> np.ndarray:
    """Points drawn uniformly (by area) on the triangles of ``mesh``.

    Args:
        mesh: triangle mesh with at least one face of positive area.
        count: number of points, >= 0.
        seed: random seed.

    Returns:
        (count, 3) float64 points in the mesh's unit.
    """
    if count < 0:
        raise ValidationError(f"`count` must be >= 0, got {count}")
    areas = mesh.face_areas()
    total = float(areas.sum())
    if mesh.n_faces == 0 or total <= 0:
        raise ValidationError("the mesh has no triangle of positive area to sample")
    rng = np.random.default_rng(seed)
    face = rng.choice(mesh.n_faces, size=count, p=areas / total)
    r1 = np.sqrt(rng.random(count))
    r2 = rng.random(count)
    tri = mesh.triangles()[face]
    w0 = (1 - r1)[:, None]
    w1 = (r1 * (1 - r2))[:, None]
    w2 = (r1 * r2)[:, None]
    return np.asarray(w0 * tri[:, 0] + w1 * tri[:, 1] + w2 * tri[:, 2], dtype=np.float64)


def _to_cloud_distances(points: np.ndarray, cloud: np.ndarray) -> np.ndarray:
    dist, _ = cKDTree(cloud).query(points, k=1)
    return np.asarray(dist, dtype=np.float64)


def _referenced(mesh: Mesh) -> np.ndarray:
    used = np.zeros(mesh.n_vertices, dtype=bool)
    used[mesh.faces.ravel()] = True
    return np.asarray(mesh.vertices[used])


def mesh_deviation(
    mesh: Mesh,
    reference: Mesh | PointCloud,
    *,
    bins: int = 20,
    surface_samples: int = 0,
    seed: int = 0,
) -> DeviationReport:
    """Distances between ``mesh`` and a reference cloud or mesh, both directions.

    Args:
        mesh: the mesh to assess, at least one face; vertices (n, 3) float64 in its unit.
        reference: ground truth in the same unit: a ``Mesh`` (point-to-surface distances both
            ways) or a ``PointCloud`` (reference points -> mesh surface, and mesh vertices ->
            nearest reference point).
        bins: number of histogram bins (>= 1) of the primary distances.
        surface_samples: extra points drawn uniformly on the mesh's triangles and added to its
            vertices for the forward direction (0: vertices only). Needed for meshes with large
            triangles, whose vertices alone under-estimate the Hausdorff distance.
        seed: random seed of the surface samples.

    Returns:
        DeviationReport; distances in the mesh's unit.

    Raises:
        ValidationError: no faces, an empty reference, mismatched units or bad options.

    Example:
        >>> from meshwright.core.mesh import Mesh
        >>> tri = Mesh(np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]]), np.array([[0, 1, 2]]))
        >>> shifted = tri.replace(vertices=tri.vertices + [0, 0, 0.5])
        >>> round(mesh_deviation(tri, shifted).rms, 6)
        0.5
    """
    if not isinstance(mesh, Mesh):
        raise ValidationError(f"`mesh` must be a Mesh, got {type(mesh).__name__}")
    if mesh.n_faces == 0:
        raise ValidationError("`mesh` has no faces: deviation needs a triangle mesh")
    if isinstance(bins, bool) or not isinstance(bins, int | np.integer) or bins < 1:
        raise ValidationError(f"`bins` must be an integer >= 1, got {bins!r}")
    if surface_samples < 0:
        raise ValidationError(f"`surface_samples` must be >= 0, got {surface_samples}")
    if not isinstance(reference, Mesh | PointCloud):
        raise ValidationError(
            f"`reference` must be a Mesh or a PointCloud, got {type(reference).__name__}"
        )
    if mesh.unit and reference.unit and mesh.unit != reference.unit:
        raise ValidationError(
            f"`mesh` is in unit {mesh.unit!r} but `reference` in {reference.unit!r}: "
            "convert one of them first"
        )
    forward_points = _referenced(mesh)
    if surface_samples:
        extra = sample_surface_points(mesh, surface_samples, seed=seed)
        forward_points = np.concatenate([forward_points, extra])
    if isinstance(reference, Mesh):
        if reference.n_faces == 0:
            raise ValidationError("the reference mesh has no faces")
        kind = "mesh"
        forward = point_to_mesh_distances(forward_points, reference)
        backward = point_to_mesh_distances(_referenced(reference), mesh)
        primary_name, primary = "forward", forward
    else:
        if len(reference) == 0:
            raise TooFewPointsError("the reference cloud is empty")
        kind = "cloud"
        forward = _to_cloud_distances(forward_points, np.asarray(reference.points))
        backward = point_to_mesh_distances(reference.points, mesh)
        primary_name, primary = "backward", backward
    fstats = distance_statistics(forward)
    bstats = distance_statistics(backward)
    top = float(primary.max())
    counts, edges = np.histogram(primary, bins=int(bins), range=(0.0, top if top > 0 else 1.0))
    pstats = fstats if primary_name == "forward" else bstats
    return DeviationReport(
        reference_kind=kind,
        unit=mesh.unit or reference.unit,
        forward=fstats,
        backward=bstats,
        primary=primary_name,
        rms=pstats["rms"],
        mean=pstats["mean"],
        hausdorff=max(fstats["max"], bstats["max"]),
        histogram_edges=tuple(float(e) for e in edges),
        histogram_counts=tuple(int(c) for c in counts),
    )
