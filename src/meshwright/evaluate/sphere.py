"""Sphere accuracy test (seed 004, section 6): radius of a scanned sphere, two ways.

**Intersecting normals** (the seed, eq. 16-18): the cloud is meshed with the seed's nodal grid
(:func:`meshwright.surface.nodal.nodal_grid_mesh`, equilateral triangles of side ``spacing``).
Every interior node has six triangles (the seed's "surface patches") around it, forming three
pairs of opposite patches. For a pair, the line through each patch's centroid ``p_1``, ``p_2``
along its normal is prolonged towards the centre; with noise the two lines do not meet, and
their intersection is estimated as the midpoint of the segment ``s`` perpendicular to both
(Forsyth and Ponce's triangulation). Eq. 16, ``a p_1 + c (p_1 × Rᵀ p_2) = T + b Rᵀ p_2``, is
written there in the frames of the two patches; in one common frame, with the normals
``n_1, n_2`` as ray directions and ``T = p_2 - p_1``, it reads
``p_1 + a n_1 + c (n_1 × n_2) = p_2 + b n_2`` (three equations for ``a, b, c``) and the
midpoint is ``p_1 + a n_1 + (c / 2)(n_1 × n_2)``. The radius of the pair is the distance from
that midpoint to the node; the node's radius ``R_j`` is the mean over its three pairs
(pairs whose normals are parallel within 1e-9 give no intersection and are skipped).
Eq. 17: ``R̄ = Σ R_j / n`` over the ``n`` nodes. Eq. 18, the standard deviation, is printed in
the seed without the square of ``(R_i - R̄)`` (that sum is zero); the sample standard deviation
``Sd = sqrt(Σ (R_i - R̄)² / (n - 1))`` it means is used. The centre is the mean of the
midpoints.

The seed's method is weak: opposite patches of a node are only ``~spacing`` apart, so their
normals differ by a small angle (about ``spacing / R``) and noise in the normals moves the
intersection far along the rays; the midpoint is also biased (a noisy normal is never
"more parallel" on average). **Least squares** beside it: the geometric sphere fit of
:func:`meshwright.cloud.fitting.fit_sphere` (orthogonal distances, all points), or
:func:`meshwright.cloud.fitting_ransac.ransac_sphere` when the scan holds other surfaces (a
floor) and a ``ransac_threshold`` is given; both methods then use the RANSAC inliers.

:func:`sphere_accuracy_table` gives the seed's Table 1 (radius, error, Sd, nodes per
distance) for several scans of one sphere. Hand-written: the normal-intersection estimate (no
library implements it); everything else is library code.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from meshwright.cloud.fitting import fit_sphere
from meshwright.cloud.fitting_ransac import ransac_sphere
from meshwright.core.checks import check_positive, frozen
from meshwright.core.errors import DegenerateGeometryError, TooFewPointsError, ValidationError
from meshwright.core.pointcloud import PointCloud

Method = Literal["normals", "least_squares"]
METHODS: tuple[str, ...] = ("normals", "least_squares")
_PARALLEL = 1e-9


@dataclass(frozen=True, eq=False)
class SphereEstimate:
    """A sphere radius estimate.

    Attributes:
        method: ``"normals"`` (intersecting normals of opposite patches) or
            ``"least_squares"`` (geometric sphere fit).
        radius: estimated radius ``R̄`` (input unit).
        center: (3,) float64 estimated centre (input unit).
        rms: RMS of the points' distances to the estimated sphere, ``|x - c| - R̄`` (input
            unit), over the points used.
        sd: standard deviation: of the per-node radii (normals, eq. 18) or the fit's radius
            standard deviation (least squares), input unit.
        n_nodes: nodes that gave a radius (normals) or points fitted (least squares).
        n_points: points used.
        diameter: the given true diameter or None; ``error``: ``|r - R̄|`` with
            ``r = diameter / 2`` (None without a diameter), input unit.
        node_radii: (n_nodes,) float64 per-node radii ``R_j`` (normals; empty otherwise).
    """

    method: str
    radius: float
    center: np.ndarray
    rms: float
    sd: float
    n_nodes: int
    n_points: int
    diameter: float | None
    error: float | None
    node_radii: np.ndarray

    def as_dict(self) -> dict[str, Any]:
        """Plain floats and lists (for JSON and tables)."""
        return {
            "method": self.method,
            "radius": self.radius,
            "center": self.center.tolist(),
            "rms": self.rms,
            "sd": self.sd,
            "n_nodes": self.n_nodes,
            "n_points": self.n_points,
            "diameter": self.diameter,
            "error": self.error,
        }


@dataclass(frozen=True)
class SphereTableRow:
    """One row of the accuracy table: one scan, one method (lengths in the scans' unit)."""

    distance: float
    method: str
    radius: float
    error: float | None
    sd: float
    rms: float
    n_nodes: int


def sphere_points(cloud: PointCloud | Any, *, min_points: int = 5) -> np.ndarray:
    """(n, 3) float64 finite points of a cloud; clear errors for NaN, shape, too few, collinear.

    Raises:
        ValidationError: not (n, 3), or non-finite coordinates. TooFewPointsError: n <
            ``min_points``. DegenerateGeometryError: identical, collinear or coplanar points.
    """
    raw = cloud.points if isinstance(cloud, PointCloud) else cloud
    try:
        pts = np.asarray(raw, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValidationError(f"the sphere points must be an (n, 3) array: {exc}") from None
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValidationError(f"the sphere points must be (n, 3), got shape {pts.shape}")
    bad = int((~np.isfinite(pts).all(axis=1)).sum())
    if bad:
        raise ValidationError(
            f"{bad} of the {len(pts)} points have NaN/inf coordinates: drop them first"
        )
    if len(pts) < min_points:
        raise TooFewPointsError(
            f"a sphere estimate needs at least {min_points} points, got {len(pts)}"
        )
    w = np.linalg.svd(pts - pts.mean(axis=0), compute_uv=False)
    if w[0] <= 1e-12 * max(1.0, float(np.abs(pts).max())):
        raise DegenerateGeometryError(f"the {len(pts)} points are identical: no sphere")
    if w[1] <= 1e-9 * w[0]:
        raise DegenerateGeometryError(f"the {len(pts)} points are collinear: no sphere")
    if w[2] <= 1e-9 * w[0]:
        raise DegenerateGeometryError(f"the {len(pts)} points are coplanar: no sphere")
    return pts


def _error(radius: float, diameter: float | None) -> float | None:
    return None if diameter is None else abs(diameter / 2.0 - radius)


def _sphere_rms(pts: np.ndarray, center: np.ndarray, radius: float) -> float:
    r = np.linalg.norm(pts - center, axis=1) - radius
    return float(np.sqrt(np.mean(r * r)))


def _select(
    pts: np.ndarray, ransac_threshold: float | None, radius_range: tuple[float, float] | None
) -> np.ndarray:
    if ransac_threshold is None:
        return pts
    thr = check_positive(ransac_threshold, "ransac_threshold")
    fit = ransac_sphere(pts, thr, radius_range=radius_range)
    inliers = pts[np.asarray(fit.inliers, dtype=bool)]
    if len(inliers) < 5:
        raise TooFewPointsError(
            f"only {len(inliers)} points lie within {thr:g} of the RANSAC sphere: "
            "raise `ransac_threshold`"
        )
    return inliers


def default_spacing(pts: np.ndarray, *, nodes: int = 450) -> float:
    """Grid side that gives about ``nodes`` nodes over the cloud's projected footprint.

    The footprint is the bounding ellipse of the points projected on their least-squares
    plane (``π/4`` of its bounding box); an equilateral node covers ``t² √3 / 2``. The seed's
    sphere had 324 to 472 nodes.
    """
    q = pts - pts.mean(axis=0)
    _, _, vt = np.linalg.svd(q, full_matrices=False)
    uv = q @ vt[:2].T
    ext = uv.max(axis=0) - uv.min(axis=0)
    area = np.pi / 4.0 * float(ext[0] * ext[1])
    return float(np.sqrt(area / (nodes * np.sqrt(3.0) / 2.0)))


def _view_plane(pts: np.ndarray, view: Any) -> Any:
    if view is None:
        return "fit"
    v = np.asarray(view, dtype=np.float64)
    if v.shape != (3,) or not np.isfinite(v).all() or np.linalg.norm(v) == 0:
        raise ValidationError(f"`view` must be a non-zero (3,) direction, got {view!r}")
    return v / np.linalg.norm(v)


def ray_midpoints(
    p1: np.ndarray, n1: np.ndarray, p2: np.ndarray, n2: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Midpoints of the common perpendiculars of lines ``p1 + a n1`` and ``p2 + b n2`` (eq. 16).

    Args: (m, 3) float64 points and directions. Returns (m, 3) midpoints and an (m,) bool
    mask of the pairs that intersect (directions not parallel); others hold NaN.
    """
    cross = np.cross(n1, n2)
    # Columns [n1, -n2, cross] times (a, b, c) = p2 - p1.
    A = np.stack([n1, -n2, cross], axis=2)
    norm = np.linalg.norm(cross, axis=1) / (np.linalg.norm(n1, axis=1) * np.linalg.norm(n2, axis=1))
    ok = norm > _PARALLEL
    mid = np.full(p1.shape, np.nan)
    if ok.any():
        sol = np.linalg.solve(A[ok], (p2 - p1)[ok][:, :, None])[:, :, 0]
        a, c = sol[:, 0], sol[:, 2]
        mid[ok] = p1[ok] + a[:, None] * n1[ok] + 0.5 * c[:, None] * cross[ok]
    return mid, ok


def _circumcentres(tri: np.ndarray) -> np.ndarray:
    """(m, 3) circumcentres of (m, 3, 3) triangles (centroid where degenerate)."""
    a = tri[:, 0] - tri[:, 2]
    b = tri[:, 1] - tri[:, 2]
    axb = np.cross(a, b)
    den = 2.0 * np.einsum("ij,ij->i", axb, axb)
    num = np.cross(
        np.einsum("ij,ij->i", a, a)[:, None] * b - np.einsum("ij,ij->i", b, b)[:, None] * a, axb
    )
    good = den > 0
    out = tri.mean(axis=1)
    out[good] = tri[good, 2] + num[good] / den[good, None]
    return out


def _node_pairs(
    vertices: np.ndarray, faces: np.ndarray, frame_axes: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Interior nodes with six triangles, and their three pairs of opposite triangles.

    Returns (k,) node indices and two (k, 3) arrays of face indices (face a[i, j] is
    opposite face b[i, j] around node i).
    """
    m = len(faces)
    vf_v = faces.ravel()
    vf_f = np.repeat(np.arange(m), 3)
    order = np.argsort(vf_v, kind="stable")
    vf_v, vf_f = vf_v[order], vf_f[order]
    nodes, start, count = np.unique(vf_v, return_index=True, return_counts=True)
    full = count == 6
    nodes, start = nodes[full], start[full]
    if len(nodes) == 0:
        return nodes, np.zeros((0, 3), np.int64), np.zeros((0, 3), np.int64)
    ring = vf_f[start[:, None] + np.arange(6)]  # (k, 6) faces around each node
    centroid = vertices[faces[ring]].mean(axis=2)  # (k, 6, 3)
    rel = (centroid - vertices[nodes][:, None, :]) @ frame_axes[:2].T  # (k, 6, 2) in plane
    ang = np.arctan2(rel[..., 1], rel[..., 0])
    ring = np.take_along_axis(ring, np.argsort(ang, axis=1), axis=1)
    return nodes, ring[:, :3], ring[:, 3:]


def sphere_from_normals(
    cloud: PointCloud | Any,
    *,
    spacing: float | None = None,
    diameter: float | None = None,
    view: Any = None,
    ransac_threshold: float | None = None,
    radius_range: tuple[float, float] | None = None,
    origin: Literal["centroid", "circumcentre"] = "centroid",
    depth: Literal["point", "fit"] = "point",
) -> SphereEstimate:
    """The seed's radius estimate: intersecting normals of opposite patches (eq. 16-18).

    Args:
        cloud: ``PointCloud`` or (n, 3) float64 points of (a cap of) the sphere, any length
            unit ("input unit"), n >= 5, not coplanar.
        spacing: side of the nodal grid's triangles, input unit, > 0 (default
            :func:`default_spacing`: about 450 nodes, like the seed's Table 1).
        diameter: true diameter, input unit, > 0, for the error (optional).
        view: (3,) projection direction of the grid (the scanner's viewing direction);
            default the normal of the points' least-squares plane.
        ransac_threshold: if given (input unit), only the inliers of a RANSAC sphere are used
            (scans with a floor or clutter); ``radius_range`` bounds its hypotheses.
        origin: where each patch's normal line starts: ``"centroid"`` (the seed) or
            ``"circumcentre"`` (not in the seed: for a triangle with its corners on a sphere
            the normal through the circumcentre passes through the centre exactly, while
            the one through the centroid of a sheared triangle near the sphere's rim misses
            it by a fraction of a millimetre, which the near-parallel rays magnify).

        depth: the nodal mesh's vertex heights (:func:`~meshwright.surface.nodal.nodal_grid_mesh`):
            ``"point"`` (the seed: raw measured points) or ``"fit"`` (local least-squares
            heights, less noise in the patch normals).

    Returns:
        :class:`SphereEstimate` (method ``"normals"``).

    Raises:
        TooFewPointsError: too few points, or no interior node with six patches (spacing
            too large or too small for the cloud). DegenerateGeometryError: collinear or
            coplanar points, or no pair of patches whose normals intersect.
        ValidationError: NaN/inf, bad options.
    """
    from meshwright.surface.nodal import nodal_grid_mesh
    from meshwright.surface.resample import projection_frame

    if origin not in ("centroid", "circumcentre"):
        raise ValidationError(f"`origin` must be 'centroid' or 'circumcentre', got {origin!r}")
    pts = _select(sphere_points(cloud), ransac_threshold, radius_range)
    d = None if diameter is None else check_positive(diameter, "diameter")
    t = default_spacing(pts) if spacing is None else check_positive(spacing, "spacing")
    plane = _view_plane(pts, view)
    mesh, _ = nodal_grid_mesh(pts, spacing=t, plane=plane, depth=depth)
    frame = projection_frame(pts, plane)
    v = np.asarray(mesh.vertices)
    f = np.asarray(mesh.faces)
    nodes, fa, fb = _node_pairs(v, f, frame.axes)
    if len(nodes) == 0:
        raise TooFewPointsError(
            f"no node of the grid (side {t:g}) has six patches around it: choose a spacing "
            "between the point spacing and a tenth of the sphere's extent"
        )
    tri = v[f]
    cen = tri.mean(axis=1) if origin == "centroid" else _circumcentres(tri)
    nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    a, b = fa.ravel(), fb.ravel()
    mid, ok = ray_midpoints(cen[a], nrm[a], cen[b], nrm[b])
    node_pt = np.repeat(v[nodes], 3, axis=0)
    pair_r = np.linalg.norm(mid - node_pt, axis=1).reshape(-1, 3)
    ok3 = ok.reshape(-1, 3)
    has = ok3.any(axis=1)
    cnt = ok3.sum(axis=1)
    node_r = np.where(ok3, np.nan_to_num(pair_r), 0.0).sum(axis=1) / np.maximum(cnt, 1)
    node_r = node_r[has]
    if len(node_r) == 0:
        raise DegenerateGeometryError(
            "the normals of opposite patches are parallel at every node: the surface is "
            "flat, not a sphere"
        )
    radius = float(node_r.mean())  # eq. 17
    sd = float(node_r.std(ddof=1)) if len(node_r) > 1 else 0.0  # eq. 18
    center = np.mean(mid[ok], axis=0)
    return SphereEstimate(
        "normals",
        radius,
        frozen(center),
        _sphere_rms(pts, center, radius),
        sd,
        len(node_r),
        len(pts),
        d,
        _error(radius, d),
        frozen(node_r),
    )


def sphere_least_squares(
    cloud: PointCloud | Any,
    *,
    diameter: float | None = None,
    ransac_threshold: float | None = None,
    radius_range: tuple[float, float] | None = None,
) -> SphereEstimate:
    """Geometric least-squares sphere fit (``cloud.fitting.fit_sphere``), optionally RANSAC.

    Args:
        cloud: ``PointCloud`` or (n, 3) float64 points, input unit, n >= 5, not coplanar.
        diameter: true diameter, input unit, > 0, for the error (optional).
        ransac_threshold: inlier distance (input unit) of a RANSAC sphere
            (``cloud.fitting_ransac.ransac_sphere``, refined on its inliers); default a plain
            fit of all points. ``radius_range``: bounds of the RANSAC hypotheses.

    Returns:
        :class:`SphereEstimate` (method ``"least_squares"``; ``sd`` is the fit's radius
        standard deviation, ``n_nodes`` the points fitted).

    Raises:
        TooFewPointsError, DegenerateGeometryError, ValidationError: as
        :func:`sphere_from_normals`.
    """
    pts = sphere_points(cloud)
    d = None if diameter is None else check_positive(diameter, "diameter")
    if ransac_threshold is None:
        fit = fit_sphere(pts)
        used = pts
    else:
        thr = check_positive(ransac_threshold, "ransac_threshold")
        rf = ransac_sphere(pts, thr, radius_range=radius_range)
        used = pts[np.asarray(rf.inliers, dtype=bool)]
        fit = fit_sphere(used)
    radius = float(fit.radius)
    center = np.asarray(fit.center, dtype=np.float64)
    return SphereEstimate(
        "least_squares",
        radius,
        frozen(center.copy()),
        _sphere_rms(used, center, radius),
        float(fit.radius_std),
        len(used),
        len(used),
        d,
        _error(radius, d),
        frozen(np.zeros(0)),
    )


def evaluate_sphere(
    cloud: PointCloud | Any,
    *,
    diameter: float | None = None,
    methods: Sequence[str] = METHODS,
    spacing: float | None = None,
    view: Any = None,
    ransac_threshold: float | None = None,
    radius_range: tuple[float, float] | None = None,
) -> dict[str, SphereEstimate]:
    """Both radius estimates of one sphere scan: ``{"normals": ..., "least_squares": ...}``.

    Args: as :func:`sphere_from_normals` and :func:`sphere_least_squares`; ``methods`` picks
    a subset of ``("normals", "least_squares")``.
    """
    bad = [m for m in methods if m not in METHODS]
    if bad or not methods:
        raise ValidationError(
            f"`methods` must name some of {', '.join(METHODS)}, got {list(methods)!r}"
        )
    pts = _select(sphere_points(cloud), ransac_threshold, radius_range)
    out: dict[str, SphereEstimate] = {}
    for m in methods:
        if m == "normals":
            out[m] = sphere_from_normals(pts, spacing=spacing, diameter=diameter, view=view)
        else:
            out[m] = sphere_least_squares(pts, diameter=diameter)
    return out


def sphere_accuracy_table(
    scans: Sequence[tuple[float, PointCloud | Any]],
    *,
    diameter: float,
    methods: Sequence[str] = METHODS,
    spacing: float | None = None,
    view: Any = None,
    ransac_threshold: float | None = None,
) -> list[SphereTableRow]:
    """The accuracy table against distance (the seed's Table 1) for scans of one sphere.

    Args:
        scans: ``(distance, cloud)`` pairs, the sensor-to-sphere distance and its scan (same
            unit for all), at least one.
        diameter: the sphere's true diameter (the scans' unit), > 0.
        methods, spacing, view, ransac_threshold: as :func:`evaluate_sphere` (one spacing
            for all scans; default per scan :func:`default_spacing`).

    Returns:
        one :class:`SphereTableRow` per scan and method, ordered by distance then method.
    """
    d = check_positive(diameter, "diameter")
    if not scans:
        raise ValidationError("the accuracy table needs at least one (distance, scan) pair")
    rows: list[SphereTableRow] = []
    for distance, cloud in sorted(scans, key=lambda s: float(s[0])):
        est = evaluate_sphere(
            cloud,
            diameter=d,
            methods=methods,
            spacing=spacing,
            view=view,
            ransac_threshold=ransac_threshold,
        )
        for m in methods:
            e = est[m]
            rows.append(
                SphereTableRow(float(distance), m, e.radius, e.error, e.sd, e.rms, e.n_nodes)
            )
    return rows
