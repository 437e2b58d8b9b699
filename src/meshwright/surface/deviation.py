"""Deviation of a mesh from a reference cloud or mesh, in both directions, each named.

Two directions, because each one misses a different failure, and they are reported side by
side, never mixed under one label:

- **to_reference**: from the mesh (its vertices, plus optional samples on its triangles) to the
  reference: how far the mesh strays from the truth (bubbles, background sheets, over-smoothing
  show up here).
- **from_reference**: from the reference (its points, or its vertices plus optional samples on
  its triangles) to the mesh surface: how much of the truth the mesh misses (holes, trimmed
  parts).

Each direction has its count, mean, RMS, median, 95th percentile, max and a histogram; the
symmetric Hausdorff distance is the larger of the two maxima.

Point-to-surface distances come from :func:`meshwright.evaluate.distances.point_to_mesh_distances`
(Open3D's ``RaycastingScene``, exact closest points on the triangles); distances to a *cloud*
reference are nearest-neighbour distances from scipy's ``cKDTree`` (point to point: they are
at least the cloud's sampling gap, an upper bound of the distance to the sampled surface).
Only the bookkeeping (directions, Hausdorff, histograms) is written here.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from meshwright.core.errors import TooFewPointsError, ValidationError
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.evaluate.distances import distance_statistics, point_to_mesh_distances

DIRECTIONS = ("to_reference", "from_reference")


@dataclass(frozen=True)
class DirectionStats:
    """Distances measured in one direction, in the report's unit.

    Attributes:
        measured: what was measured, in words (from which points to what).
        count: number of distances.
        mean, rms, median, p95, max: statistics of the absolute distances.
        histogram_edges: (bins + 1,) bin edges, from 0 to ``max``.
        histogram_counts: (bins,) number of distances in each bin.
    """

    measured: str
    count: int
    mean: float
    rms: float
    median: float
    p95: float
    max: float
    histogram_edges: tuple[float, ...]
    histogram_counts: tuple[int, ...]

    @classmethod
    def of(cls, distances: np.ndarray, measured: str, bins: int) -> DirectionStats:
        """Statistics and histogram of ``distances`` (n,) float64."""
        stats = distance_statistics(distances)
        top = stats["max"]
        counts, edges = np.histogram(
            np.abs(distances), bins=int(bins), range=(0.0, top if top > 0 else 1.0)
        )
        return cls(
            measured=measured,
            count=int(stats["count"]),
            mean=stats["mean"],
            rms=stats["rms"],
            median=stats["median"],
            p95=stats["p95"],
            max=stats["max"],
            histogram_edges=tuple(float(e) for e in edges),
            histogram_counts=tuple(int(c) for c in counts),
        )

    def to_metrics(self) -> dict[str, Any]:
        """JSON-ready dict (plain numbers in the report's unit)."""
        return {
            "measured": self.measured,
            "count": self.count,
            "mean": self.mean,
            "rms": self.rms,
            "median": self.median,
            "p95": self.p95,
            "max": self.max,
            "histogram": {
                "edges": list(self.histogram_edges),
                "counts": list(self.histogram_counts),
            },
        }


@dataclass(frozen=True)
class DeviationReport:
    """Distances between a mesh and a reference, in the mesh's unit, both directions.

    Attributes:
        reference_kind: ``"mesh"`` or ``"cloud"``.
        unit: length unit of every distance (None if unknown).
        to_reference: distances from the mesh (vertices, plus surface samples if asked) to
            the reference (its surface, or its nearest point for a cloud).
        from_reference: distances from the reference (points, or vertices plus surface
            samples if asked) to the mesh surface.
        hausdorff: symmetric Hausdorff distance, the larger of the two maxima.
    """

    reference_kind: str
    unit: str | None
    to_reference: DirectionStats
    from_reference: DirectionStats
    hausdorff: float

    def direction(self, name: str) -> DirectionStats:
        """``"to_reference"`` or ``"from_reference"``."""
        if name not in DIRECTIONS:
            raise ValidationError(f"direction must be one of {DIRECTIONS}, got {name!r}")
        stats: DirectionStats = getattr(self, name)
        return stats

    def to_metrics(self) -> dict[str, Any]:
        """JSON-ready dict (plain numbers in ``unit``, which is given as its own key)."""
        return {
            "reference_kind": self.reference_kind,
            "unit": self.unit,
            "to_reference": self.to_reference.to_metrics(),
            "from_reference": self.from_reference.to_metrics(),
            "hausdorff": self.hausdorff,
        }

    def flat_metrics(self, prefix: str = "deviation") -> dict[str, float]:
        """``{prefix}_to_reference_rms``, ``..._mean``, ``..._max``, the same for
        ``from_reference``, and ``{prefix}_hausdorff``: plain numbers in ``unit``."""
        out: dict[str, float] = {}
        for name in DIRECTIONS:
            stats = self.direction(name)
            for key in ("rms", "mean", "max"):
                out[f"{prefix}_{name}_{key}"] = float(getattr(stats, key))
        out[f"{prefix}_hausdorff"] = self.hausdorff
        return out

    def summary(
        self, unit: str | None = None, *, mesh: str = "mesh", reference: str = "reference"
    ) -> str:
        """One line naming both directions, e.g. ``mesh -> reference: RMS 0.1 m, mean 0.1 m,
        max 0.2 m; reference -> mesh: ...; Hausdorff 0.2 m``."""
        u = self.unit if unit is None else unit

        def text(v: float) -> str:
            return f"{v:.4g} {u}" if u else f"{v:.4g}"

        parts = []
        for name, label in (
            ("to_reference", f"{mesh} -> {reference}"),
            ("from_reference", f"{reference} -> {mesh}"),
        ):
            s = self.direction(name)
            parts.append(f"{label}: RMS {text(s.rms)}, mean {text(s.mean)}, max {text(s.max)}")
        return "; ".join(parts) + f"; Hausdorff {text(self.hausdorff)}"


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


def _mesh_points(mesh: Mesh, samples: int, seed: int) -> tuple[np.ndarray, str]:
    points = _referenced(mesh)
    if not samples:
        return points, f"{len(points):,} vertices"
    extra = sample_surface_points(mesh, samples, seed=seed)
    return np.concatenate(
        [points, extra]
    ), f"{len(points):,} vertices and {samples:,} surface samples"


def mesh_deviation(
    mesh: Mesh,
    reference: Mesh | PointCloud,
    *,
    bins: int = 20,
    surface_samples: int = 0,
    seed: int = 0,
) -> DeviationReport:
    """Distances between ``mesh`` and a reference cloud or mesh, both directions, named.

    Args:
        mesh: the mesh to assess, at least one face; vertices (n, 3) float64 in its unit.
        reference: ground truth in the same unit: a ``Mesh`` (point-to-surface distances both
            ways) or a ``PointCloud`` (reference points -> mesh surface, and mesh vertices ->
            nearest reference point).
        bins: number of histogram bins (>= 1) of each direction.
        surface_samples: extra points drawn uniformly on the triangles of the mesh (and of a
            reference mesh) and added to its vertices (0: vertices only). Needed for meshes
            with large triangles, whose vertices alone under-estimate the maxima.
        seed: random seed of the surface samples.

    Returns:
        DeviationReport; distances in the mesh's unit.

    Raises:
        ValidationError: no faces, an empty reference, mismatched units or bad options.

    Example:
        >>> from meshwright.core.mesh import Mesh
        >>> tri = Mesh(np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]]), np.array([[0, 1, 2]]))
        >>> shifted = tri.replace(vertices=tri.vertices + [0, 0, 0.5])
        >>> dev = mesh_deviation(tri, shifted)
        >>> round(dev.to_reference.rms, 6), round(dev.from_reference.max, 6)
        (0.5, 0.5)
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
    mesh_points, mesh_what = _mesh_points(mesh, surface_samples, seed)
    if isinstance(reference, Mesh):
        if reference.n_faces == 0:
            raise ValidationError("the reference mesh has no faces")
        kind = "mesh"
        ref_points, ref_what = _mesh_points(reference, surface_samples, seed + 1)
        to_ref = point_to_mesh_distances(mesh_points, reference)
        to_what = f"{mesh_what} of the mesh -> the reference surface"
    else:
        if len(reference) == 0:
            raise TooFewPointsError("the reference cloud is empty")
        kind = "cloud"
        ref_points = np.asarray(reference.points)
        ref_what = f"{len(ref_points):,} points"
        to_ref = _to_cloud_distances(mesh_points, ref_points)
        to_what = f"{mesh_what} of the mesh -> the nearest reference point"
    from_ref = point_to_mesh_distances(ref_points, mesh)
    to_stats = DirectionStats.of(to_ref, to_what, bins)
    from_stats = DirectionStats.of(
        from_ref, f"{ref_what} of the reference -> the mesh surface", bins
    )
    return DeviationReport(
        reference_kind=kind,
        unit=mesh.unit or reference.unit,
        to_reference=to_stats,
        from_reference=from_stats,
        hausdorff=max(to_stats.max, from_stats.max),
    )
