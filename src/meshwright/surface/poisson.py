"""Screened Poisson surface reconstruction with trimming of what the data does not support.

Poisson reconstruction (Kazhdan & Hoppe 2013, "Screened Poisson Surface Reconstruction",
doi:10.1145/2487228.2487237) always returns a closed (watertight) surface: where the cloud has
no data (the bottom of a scanned object, the background beyond a wall) it invents "bubbles" and
sheets. :func:`poisson_mesh` runs Open3D's implementation (the solver is Open3D's) and then
removes those parts with one or both of two criteria:

- ``"density"``: Open3D returns for every vertex the sampling density of the input points that
  support it. Measured here, it behaves like ``log2`` of the local point count (four times more
  points raise it by about 2), so a fixed *drop* below the median is a scale-free threshold:
  vertices with ``density < median - density_drop`` are removed. On a uniformly sampled closed
  sphere nothing is removed. The default drop 1.5 was chosen on the six merged bunny scans: a
  drop of 0.6 also cut real, sparsely scanned surface (grazing views; zipper-to-mesh RMS over the
  scanned part 0.9 mm instead of 0.1 mm), 1.5 keeps it (0.13 mm). ``density_quantile`` instead
  removes the given fraction of lowest-density vertices (Open3D's tutorial rule), which always
  cuts something, even on a good closed surface.
- ``"distance"``: vertices farther than ``max_distance`` from the nearest input point go (default
  ``4 x`` the mean neighbour spacing, at least two octree voxels). This catches the bubbles that
  keep a moderate density because they lie close to dense data (on an open hemisphere the
  invented half keeps densities within 2 of the median).

``trim="both"`` (the default) applies both. Faces that lose a vertex are removed, then vertices
left without a face; the mesh keeps the density as vertex attribute ``density``. Normals are
estimated and oriented with :mod:`meshwright.cloud.normals` when the cloud has none (towards
``viewpoint`` when given, by minimum spanning tree propagation otherwise). Hand-written here: only
the trimming rules and the defaults derived from the point spacing.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from scipy.spatial import cKDTree

from meshwright.core.checks import check_array, check_positive
from meshwright.core.errors import DegenerateGeometryError, TooFewPointsError, ValidationError
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.core.progress import native_output

Trim = Literal["density", "distance", "both", "none"]
TRIM_MODES: tuple[str, ...] = ("density", "distance", "both", "none")

MIN_POINTS = 10
_SPACING_SAMPLE = 20000


@dataclass(frozen=True)
class PoissonInfo:
    """What :func:`poisson_mesh` did and measured.

    Attributes:
        n_points: input points.
        normals: ``"given"``, ``"estimated+viewpoint"`` or ``"estimated+propagated"``.
        depth: octree depth used.
        scale: bounding-box scale factor used.
        spacing: mean nearest-neighbour spacing of the input, cloud unit.
        voxel_size: finest octree cell, cloud unit (``scale x extent / 2**depth``).
        trim: trimming mode.
        density_threshold: vertices below it were removed (None: not trimmed by density).
        max_distance: vertices farther from the cloud were removed, cloud unit (None: unused).
        n_vertices_raw / n_faces_raw: the untrimmed Poisson surface.
        removed_by_density / removed_by_distance: vertices each criterion removed (a vertex
            failing both counts under density).
        n_vertices / n_faces: the returned mesh.
        unit: the cloud's length unit, or None.
    """

    n_points: int
    normals: str
    depth: int
    scale: float
    spacing: float
    voxel_size: float
    trim: str
    density_threshold: float | None
    max_distance: float | None
    n_vertices_raw: int
    n_faces_raw: int
    removed_by_density: int
    removed_by_distance: int
    n_vertices: int
    n_faces: int
    unit: str | None

    def as_dict(self) -> dict[str, Any]:
        """The fields as a plain dict (for ``metrics.json``)."""
        return dataclasses.asdict(self)


def mean_spacing(points: np.ndarray, *, sample: int = _SPACING_SAMPLE, seed: int = 0) -> float:
    """Mean distance from a point to its nearest neighbour.

    Args:
        points: (n, 3) float64, n >= 2, any unit.
        sample: at most this many query points (random, seeded) are used.
        seed: random seed of the sample.

    Returns:
        the mean spacing in the points' unit.

    Raises:
        TooFewPointsError: fewer than 2 points.
        DegenerateGeometryError: all points identical.
    """
    pts = check_array(points, "points", shape=(None, 3), dtype=np.float64)
    if len(pts) < 2:
        raise TooFewPointsError(f"the spacing needs at least 2 points, got {len(pts)}")
    return _tree_spacing(cKDTree(pts), pts, sample, seed)


def _tree_spacing(tree: cKDTree, pts: np.ndarray, sample: int, seed: int) -> float:
    query = pts
    if len(pts) > sample:
        query = pts[np.random.default_rng(seed).choice(len(pts), sample, replace=False)]
    dist, _ = tree.query(query, k=2, workers=-1)
    nonzero = dist[:, 1][dist[:, 1] > 0]
    if len(nonzero) == 0:
        raise DegenerateGeometryError("all points are identical: the point spacing is zero")
    return float(nonzero.mean())


def oriented_normals(
    cloud: PointCloud, *, viewpoint: Any = None, k: int = 20
) -> tuple[PointCloud, str]:
    """The cloud with unit normals fit for surface reconstruction.

    Given normals are kept (checked to be non-zero); otherwise they are estimated by PCA of ``k``
    neighbours and oriented towards ``viewpoint`` ((3,) float64, cloud unit) if given, else by
    propagation (closed surfaces come out pointing outwards).

    Returns:
        the cloud with normals (n, 3) float64, and how they were obtained (``"given"``,
        ``"estimated+viewpoint"``, ``"estimated+propagated"``).

    Raises:
        ValidationError: given normals with zero length.
        DegenerateGeometryError: no normals and the points are collinear or identical.
    """
    from meshwright.cloud.normals import (
        estimate_normals,
        orient_normals_consistent,
        orient_normals_towards,
    )

    if cloud.normals is not None:
        length = np.linalg.norm(cloud.normals, axis=1)
        bad = int(np.count_nonzero(length < 1e-12))
        if bad:
            raise ValidationError(
                f"{bad} of the cloud's normals have zero length: drop them or re-estimate "
                "(remove the normals to have them estimated)"
            )
        return cloud.replace(normals=cloud.normals / length[:, None]), "given"
    try:
        with_normals = estimate_normals(cloud, k=k)
    except DegenerateGeometryError as exc:
        raise DegenerateGeometryError(
            f"the cloud has no normals and they cannot be estimated: {exc}"
        ) from None
    if viewpoint is not None:
        return orient_normals_towards(with_normals, viewpoint), "estimated+viewpoint"
    return orient_normals_consistent(with_normals, k=min(10, len(cloud) - 1)), (
        "estimated+propagated"
    )


def check_surface_cloud(cloud: PointCloud, what: str) -> None:
    """Raise unless ``cloud`` is a PointCloud of >= 10 points spread over more than a line.

    ``what`` names the computation in the message.
    """
    if not isinstance(cloud, PointCloud):
        raise ValidationError(f"`cloud` must be a PointCloud, got {type(cloud).__name__}")
    if len(cloud) < MIN_POINTS:
        raise TooFewPointsError(f"{what} needs at least {MIN_POINTS} points, got {len(cloud)}")
    centred = cloud.points - cloud.points.mean(axis=0)
    ev = np.linalg.eigvalsh(np.einsum("ni,nj->ij", centred, centred, optimize=False))
    if ev[2] <= 0 or ev[1] <= 1e-12 * ev[2]:
        raise DegenerateGeometryError(
            f"{what} needs points spread over a surface; these are all on one line or point"
        )


def _check_trim(trim: str) -> str:
    if trim not in TRIM_MODES:
        raise ValidationError(f"`trim` must be one of {', '.join(TRIM_MODES)}; got {trim!r}")
    return trim


def _check_depth(depth: object) -> int:
    if isinstance(depth, bool) or not isinstance(depth, int | np.integer) or not 1 <= depth <= 16:
        raise ValidationError(f"`depth` must be an integer in 1..16, got {depth!r}")
    return int(depth)


def poisson_mesh(
    cloud: PointCloud,
    *,
    depth: int = 9,
    scale: float = 1.1,
    trim: Trim = "both",
    density_drop: float = 1.5,
    density_quantile: float | None = None,
    max_distance: float | None = None,
    distance_factor: float = 4.0,
    viewpoint: Any = None,
    normal_k: int = 20,
    linear_fit: bool = False,
    workers: int = -1,
) -> tuple[Mesh, PoissonInfo]:
    """Screened Poisson surface of an oriented cloud, trimmed where the data does not support it.

    Args:
        cloud: points (n, 3) float64 in ``cloud.unit``, n >= 10; its normals (n, 3) float64 are
            used when present (their sign must point out of the object), estimated and oriented
            otherwise; colours are interpolated onto the mesh.
        depth: octree depth (1..16); the finest cell is ``scale x extent / 2**depth``.
            Each extra level needs about 4x the time and memory. Open3D's solver prints
            harmless "getValue assumes leaf node" lines to stdout when the depth is very low
            for the cloud (seen at depth 4 on 3,000 points).
        scale: ratio of the reconstruction cube to the cloud's bounding box (> 1 leaves room).
        trim: ``"both"`` (default: density, then distance), ``"density"``, ``"distance"`` or
            ``"none"`` (the closed Poisson surface, bubbles and all).
        density_drop: density trimming removes vertices whose density is more than this below
            the median (log2-like units: 1 = half the supporting points).
        density_quantile: if given (0 <= q < 1), density trimming removes this fraction of
            lowest-density vertices instead.
        max_distance: distance trimming removes vertices farther than this from the nearest
            input point, cloud unit; default ``distance_factor x`` the mean spacing, at least
            two octree voxels.
        distance_factor: multiple of the mean spacing for the default ``max_distance``.
        viewpoint: (3,) float64 sensor position in cloud unit, to orient estimated normals.
        normal_k: neighbours for normal estimation (when the cloud has no normals).
        linear_fit: Open3D's linear interpolation of the iso-value (sharper on clean data).
        workers: solver threads (-1: all cores).

    Returns:
        the mesh (vertices (v, 3) float64 in ``cloud.unit``, faces (f, 3) int64, vertex
        attribute ``density`` (v,) float64, colours when the cloud had them) and a
        :class:`PoissonInfo`.

    Raises:
        TooFewPointsError: fewer than 10 points.
        DegenerateGeometryError: points on a line, or no normals and none can be estimated.
        ValidationError: bad options or zero-length normals.

    Example:
        >>> rng = np.random.default_rng(0)
        >>> p = rng.normal(size=(3000, 3)); p /= np.linalg.norm(p, axis=1, keepdims=True)
        >>> mesh, info = poisson_mesh(PointCloud(p, normals=p), depth=5)
        >>> bool(np.abs(np.linalg.norm(mesh.vertices, axis=1) - 1).max() < 0.02)
        True
    """
    import open3d as o3d

    check_surface_cloud(cloud, "Poisson reconstruction")
    depth = _check_depth(depth)
    scale = check_positive(scale, "scale")
    trim = _check_trim(trim)  # type: ignore[assignment]
    drop = check_positive(density_drop, "density_drop")
    if density_quantile is not None and not 0.0 <= float(density_quantile) < 1.0:
        raise ValidationError(f"`density_quantile` must be in [0, 1), got {density_quantile!r}")
    factor = check_positive(distance_factor, "distance_factor")
    if max_distance is not None:
        max_distance = check_positive(max_distance, "max_distance")

    oriented, normals_how = oriented_normals(cloud, viewpoint=viewpoint, k=normal_k)
    tree = cKDTree(oriented.points)
    spacing = _tree_spacing(tree, oriented.points, _SPACING_SAMPLE, 0)
    extent = float(np.ptp(oriented.points, axis=0).max())
    voxel = scale * extent / 2**depth

    with (
        native_output("Poisson reconstruction"),
        o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error),
    ):
        raw, dens = o3d.geometry.TriangleMesh.create_from_point_cloud_poisson(
            oriented.to_open3d(),
            depth=depth,
            scale=scale,
            linear_fit=linear_fit,
            n_threads=workers,
        )
    vertices = np.asarray(raw.vertices).copy()
    faces = np.asarray(raw.triangles).astype(np.int64)
    density = np.asarray(dens).copy()
    if len(vertices) == 0 or len(faces) == 0:
        raise DegenerateGeometryError(
            "Poisson reconstruction produced no surface: check that the normals are oriented "
            "consistently and that `depth` is not too low"
        )

    keep = np.ones(len(vertices), dtype=bool)
    threshold: float | None = None
    n_density = n_distance = 0
    if trim in ("density", "both"):
        if density_quantile is not None:
            threshold = float(np.quantile(density, float(density_quantile)))
        else:
            threshold = float(np.median(density) - drop)
        keep &= density >= threshold
        n_density = int(np.count_nonzero(~keep))
    used_distance: float | None = None
    if trim in ("distance", "both"):
        used_distance = (
            max_distance if max_distance is not None else max(factor * spacing, 2.0 * voxel)
        )
        near, _ = tree.query(vertices, k=1, distance_upper_bound=used_distance, workers=-1)
        far = ~np.isfinite(near)
        n_distance = int(np.count_nonzero(far & keep))
        keep &= ~far

    colors = None
    if cloud.colors is not None and raw.has_vertex_colors():
        colors = np.clip(np.round(np.asarray(raw.vertex_colors) * 255.0), 0, 255).astype(np.uint8)
    normals = np.asarray(raw.vertex_normals).copy() if raw.has_vertex_normals() else None

    faces_kept = faces[keep[faces].all(axis=1)]
    keep = np.zeros(len(vertices), dtype=bool)
    keep[faces_kept.ravel()] = True  # vertices left without a face go too
    new_index = np.cumsum(keep) - 1
    mesh = Mesh(
        vertices[keep],
        new_index[faces_kept],
        None if colors is None else colors[keep],
        None if normals is None else normals[keep],
        vertex_attributes={"density": density[keep]},
        unit=cloud.unit,
        meta={"source": "poisson"},
    )
    info = PoissonInfo(
        n_points=len(cloud),
        normals=normals_how,
        depth=depth,
        scale=scale,
        spacing=spacing,
        voxel_size=voxel,
        trim=trim,
        density_threshold=threshold,
        max_distance=used_distance,
        n_vertices_raw=len(vertices),
        n_faces_raw=len(faces),
        removed_by_density=n_density,
        removed_by_distance=n_distance,
        n_vertices=mesh.n_vertices,
        n_faces=mesh.n_faces,
        unit=cloud.unit,
    )
    return mesh, info
