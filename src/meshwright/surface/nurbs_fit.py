"""``fit_nurbs``: seed 004's NURBS fit of a grid, a grid mesh or a cloud, end to end, checked.

Parameterise the data (grid indices or chord length for grids, the best-fit plane for clouds),
solve the linear B-spline least squares (:func:`meshwright.surface.nurbs.fit_bspline`), then
refine control points, weights, knots and foot points by Levenberg-Marquardt
(:func:`meshwright.surface.nurbs.optimize_nurbs`) on a subset spread over the domain, and
report the residuals of every point.

Where the data does not cover the parameter rectangle (the silhouette of a scanned object, a
cropped patch on a tilted plane), the control points there have (almost) no data under them:
plain least squares leaves them free, and they went hundreds of metres away on the Stanford
bunny. Both fits therefore carry a thin-plate penalty on the control net weighted by the lack
of data under each control point (:func:`meshwright.surface.nurbs.regularization`: control
points over data are hardly touched), and the surface is *trimmed*: only the parameter cells
holding data (:func:`support_grid`, one-cell gaps closed) are sampled (:meth:`NurbsFit.sample`).

The result checks itself (``NurbsFit.ok`` / ``reasons``): a trimmed sample of the surface must
stay inside the data's bounding box grown by ``BOX_MARGIN`` of its diagonal, the RMS must stay
below ``RMS_LIMIT`` of that diagonal, the Levenberg-Marquardt refinement must not end worse
than the linear fit, and the control net must be finite.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from meshwright.core import progress
from meshwright.core.checks import check_array, frozen
from meshwright.core.errors import DegenerateGeometryError, TooFewPointsError, ValidationError
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.surface.bspline import (
    NurbsSurface,
    parameterize_grid,
    parameterize_plane,
    project_points,
    sample_mesh,
)
from meshwright.surface.nurbs import (
    AUTO_SMOOTHING,
    MAX_WEIGHT,
    MIN_WEIGHT,
    SUPPORT_SMOOTHING,
    _degrees,
    _pair,
    fit_bspline,
    net_coverage,
    optimize_nurbs,
    surface_residuals,
)

__all__ = [
    "BOX_MARGIN",
    "RMS_LIMIT",
    "NurbsFit",
    "fit_memory",
    "fit_nurbs",
    "support_grid",
]

# The checked surface may leave the data's bounding box by this share of the box diagonal (or
# by twice the median point spacing, where that is more: nothing is known between points).
BOX_MARGIN = 0.05
# An RMS above this share of the box diagonal: the surface does not follow the data.
RMS_LIMIT = 0.05
# Support grid: about this many points a cell on average, at most this many cells a side.
SUPPORT_POINTS = 4
SUPPORT_MAX_CELLS = 256
# Samples a side of the trimmed surface the library checks against the bounding box.
CHECK_SAMPLES = 101
# A control point counts as over data when at least this share of its basis lies over data.
COVERED = 0.5
# A sampled vertex is over data when a data point lies within this many times that point's
# distance to its 4th neighbour (the local point spacing, about 1-1.5 spacings; at most twice
# the median one, so isolated points do not carry the surface) plus twice its residual.
GAP_FACTOR = 1.0
# Fewer data points than this per control point over data: the net follows the noise.
MIN_POINTS_PER_CONTROL = 4.0
# More than this share of the faces over the data's parameter region dropped for being far from
# every data point: the surface bulges between the data.
BULGE_LIMIT = 0.2


def _length(value: float, unit: str | None) -> str:
    return f"{value:.4g} {unit}" if unit else f"{value:.4g}"


@dataclass(frozen=True)
class NurbsFit:
    """Result of :func:`fit_nurbs`: surface, parameters, residual statistics and checks.

    Attributes:
        surface: the fitted surface.
        uv: (n, 2) float64 final data parameters.
        residuals: (n,) float64 distances ``|S(u_k, v_k) - M_k|`` in ``unit``.
        rms, max_error: RMS and maximum of ``residuals`` (after LM if it ran).
        rms_linear, max_linear: the same after the linear B-spline fit (before LM).
        history: LM cost per iteration (empty without LM). n_iterations: LM iterations.
        parameterization: ``"given"``, ``"grid"``, ``"grid_index"`` or ``"plane"``.
        smoothing: the global thin-plate weight the fits used (relative, unitless).
        support_smoothing: the thin-plate weight where data is missing (relative, unitless).
        message: LM status text (or why it did not run). unit: length unit or None.
        support: (k, k) bool parameter cells over the domain that hold data (gaps of one
            cell closed); the trimmed surface is sampled over these.
        coverage: (nu, nv) float64 share of each control point's basis over data (0..1).
        points: (n, 3) float64 the data points. gap: (n,) float64 how far from each data
            point (``GAP_FACTOR`` local spacings + twice its residual) a sampled vertex still
            counts as over data.
        data_min, data_max: (3,) float64 bounding box of the data, in ``unit``.
        box_excess: how far (in ``unit``) the checked trimmed sample of the surface leaves
            that box (0 inside). box_margin: the allowed excess (``BOX_MARGIN`` of the box
            diagonal, at least twice the median point spacing).
        far_share: share of the checked sample's faces over the data's parameter region
            that lie far from every data point (dropped by the trimming).
        ok: whether every check passed. reasons: why not (empty when ok).
    """

    surface: NurbsSurface
    uv: np.ndarray
    residuals: np.ndarray
    rms: float
    max_error: float
    rms_linear: float
    max_linear: float
    history: tuple[float, ...] = ()
    n_iterations: int = 0
    parameterization: str = "plane"
    smoothing: float = 0.0
    message: str = ""
    unit: str | None = None
    support_smoothing: float = 0.0
    support: np.ndarray = field(default_factory=lambda: np.ones((1, 1), dtype=bool))
    coverage: np.ndarray = field(default_factory=lambda: np.ones((1, 1)))
    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    gap: np.ndarray = field(default_factory=lambda: np.zeros(0))
    far_share: float = 0.0
    data_min: np.ndarray = field(default_factory=lambda: np.full(3, -np.inf))
    data_max: np.ndarray = field(default_factory=lambda: np.full(3, np.inf))
    box_excess: float = 0.0
    box_margin: float = math.inf
    ok: bool = True
    reasons: tuple[str, ...] = ()

    def sample_cells(self, nu: int, nv: int) -> np.ndarray:
        """(nu - 1, nv - 1) bool: the cells of an ``nu x nv`` sampling that lie over data (the
        majority of 3 x 3 probe points in the cell fall in ``support`` cells)."""
        k_u, k_v = self.support.shape
        probes = (np.arange(3) + 0.5) / 3

        def cells(n: int, k: int) -> np.ndarray:  # (n - 1, 3) support index of each probe
            frac = (np.arange(n - 1)[:, None] + probes[None, :]) / (n - 1)
            return np.floor(frac * k).astype(np.int64).clip(0, k - 1)

        iu, iv = cells(nu, k_u), cells(nv, k_v)
        votes = np.zeros((nu - 1, nv - 1), dtype=np.uint8)
        for a in range(3):
            rows = self.support[iu[:, a]]
            for b in range(3):
                votes += rows[:, iv[:, b]]
        return votes >= 5

    def sample(self, nu: int = 60, nv: int = 60, *, trim: bool = True) -> Mesh:
        """The surface sampled on an ``nu x nv`` parameter grid (see
        :func:`~meshwright.surface.bspline.sample_mesh`), by default trimmed to where data
        supports it: the parameter cells over data (:meth:`sample_cells`), less the faces with
        a vertex far from every data point (:meth:`near_data`)."""
        return self._sample(nu, nv, trim)[0]

    def _sample(self, nu: int, nv: int, trim: bool) -> tuple[Mesh, int]:
        """The (trimmed) sample and how many faces over data cells were dropped as far."""
        for name, value in (("nu", nu), ("nv", nv)):
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 2:
                raise ValidationError(f"`{name}` must be an int >= 2, got {value!r}")
        nu, nv = int(nu), int(nv)
        if not trim:
            return sample_mesh(self.surface, nu, nv), 0
        cells = self.sample_cells(nu, nv)
        mesh = sample_mesh(self.surface, nu, nv, cells=cells)
        if len(self.points) == 0 or mesh.n_faces == 0:
            return mesh, 0
        near = self.near_data(mesh.vertices)
        keep = near[mesh.faces].all(axis=1)
        if keep.all():
            return mesh, 0
        faces = mesh.faces[keep]
        used = np.unique(faces)
        remap = np.full(mesh.n_vertices, -1, dtype=np.int64)
        remap[used] = np.arange(len(used))
        assert mesh.vertex_normals is not None
        trimmed = Mesh(
            mesh.vertices[used], remap[faces], vertex_normals=mesh.vertex_normals[used],
            vertex_attributes={"uv": mesh.vertex_attributes["uv"][used]}, unit=mesh.unit,
        )  # fmt: skip
        return trimmed, int((~keep).sum())

    def near_data(self, vertices: Any) -> np.ndarray:
        """(m,) bool: whether each point lies within ``gap`` of its nearest data point."""
        from scipy.spatial import cKDTree

        V = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
        if len(self.points) == 0:
            return np.ones(len(V), dtype=bool)
        ok = np.all(np.isfinite(V), axis=1)
        near = np.zeros(len(V), dtype=bool)
        dist, idx = cKDTree(self.points).query(V[ok], k=1)
        near[ok] = dist <= self.gap[idx]
        return near

    def excess(self, vertices: Any) -> float:
        """How far (in ``unit``) the points ``vertices`` (m, 3) leave the data's bounding box."""
        V = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
        if len(V) == 0:
            return 0.0
        if not np.all(np.isfinite(V)):
            return math.inf
        out = np.maximum(np.maximum(self.data_min - V, V - self.data_max), 0.0)
        return float(np.sqrt((out**2).sum(axis=1)).max())

    def box_reason(self, excess: float) -> str | None:
        """The failed-check text for a sample leaving the box by ``excess``, or None."""
        if excess <= self.box_margin:
            return None
        return (
            f"the sampled surface leaves the data's bounding box by "
            f"{_length(excess, self.unit)} (allowed {_length(self.box_margin, self.unit)}): the "
            "data does not support the control net there; use fewer control points or more "
            "smoothing"
        )

    def reasons_for(self, mesh: Mesh) -> tuple[str, ...]:
        """``reasons`` with the bounding-box check made on ``mesh`` (the sample a caller wrote)
        instead of the library's own check sample."""
        own = self.box_reason(self.box_excess)
        others = [r for r in self.reasons if r != own]
        reason = self.box_reason(self.excess(mesh.vertices))
        return tuple(others + ([reason] if reason else []))

    def metrics(self) -> dict[str, Any]:
        """Plain-JSON summary (``unit`` key names the unit of the distances)."""
        nu, nv = self.surface.shape
        return {
            "unit": self.unit,
            "n_points": len(self.residuals),
            "degree": [self.surface.degree_u, self.surface.degree_v],
            "n_control": [nu, nv],
            "parameterization": self.parameterization,
            "smoothing": self.smoothing,
            "support_smoothing": self.support_smoothing,
            "control_points_over_data": int(np.sum(self.coverage >= COVERED)),
            "support_cells": [int(self.support.sum()), int(self.support.size)],
            "rms_before_lm": self.rms_linear,
            "max_before_lm": self.max_linear,
            "rms": self.rms,
            "max": self.max_error,
            "box_excess": self.box_excess,
            "box_margin": self.box_margin,
            "far_share": self.far_share,
            "lm_iterations": self.n_iterations,
            "lm_cost_history": list(self.history),
            "lm_message": self.message,
            "is_rational": self.surface.is_rational,
            "ok": self.ok,
            "reasons": list(self.reasons),
        }


def _grid_uv(G: np.ndarray) -> np.ndarray:
    u, v = parameterize_grid(G)
    uu, vv = np.meshgrid(u, v, indexing="ij")
    return np.column_stack([uu.ravel(), vv.ravel()])


def _grid_params(
    points: np.ndarray, attributes: dict[str, Any], meta: dict[str, Any]
) -> tuple[np.ndarray | None, str]:
    """Parameters from a ``grid_index`` attribute: (n, 2) (row, col), or (n,) flat
    ``row * w + col`` with ``meta["grid_shape"] = (h, w)`` (``surface.grid_mesh``)."""
    gi = attributes.get("grid_index")
    if gi is None:
        return None, "plane"
    idx = np.asarray(gi)
    shape = meta.get("grid_shape")
    if idx.ndim == 1 and shape is not None and len(shape) == 2:
        h, w = int(shape[0]), int(shape[1])
        if len(idx) == h * w and np.array_equal(idx, np.arange(h * w)) and min(h, w) >= 2:
            return _grid_uv(points.reshape(h, w, 3)), "grid"
        idx = np.column_stack(np.divmod(idx.astype(np.int64), w))
    if idx.ndim != 2 or idx.shape[1] != 2:
        return None, "plane"
    ij = idx.astype(np.float64)
    lo, hi = ij.min(axis=0), ij.max(axis=0)
    if not np.all(hi > lo):
        return None, "plane"
    return (ij - lo) / (hi - lo), "grid_index"


def _data(data: Any) -> tuple[np.ndarray, np.ndarray | None, str | None, str]:
    """Points, parameters from the data's structure (or None), unit, parameterisation name."""
    if isinstance(data, Mesh):
        points = np.asarray(data.vertices)
        uv, how = _grid_params(points, dict(data.vertex_attributes), dict(data.meta))
        return points, uv, data.unit, how
    if isinstance(data, PointCloud):
        points = np.asarray(data.points)
        uv, how = _grid_params(points, dict(data.attributes), dict(data.meta))
        return points, uv, data.unit, how
    arr = np.asarray(data)
    if arr.ndim == 3:
        G = check_array(arr, "data", shape=(None, None, 3), dtype=np.float64)
        return G.reshape(-1, 3), _grid_uv(G), None, "grid"
    return check_array(arr, "data", shape=(None, 3), dtype=np.float64), None, None, "plane"


def _spread_subset(uv: np.ndarray, m: int, seed: int) -> np.ndarray:
    """(m,) sorted indices spread over the parameter domain: one point per cell of a
    ceil(sqrt(m))^2 grid over ``uv`` (so the domain's edges are covered), topped up at random."""
    k = max(1, math.isqrt(m))
    lo, hi = uv.min(axis=0), uv.max(axis=0)
    cells = np.floor((uv - lo) / np.where(hi > lo, hi - lo, 1.0) * k).clip(0, k - 1)
    key = cells[:, 0].astype(np.int64) * k + cells[:, 1].astype(np.int64)
    rng = np.random.default_rng(seed)
    order = rng.permutation(len(uv))  # a random representative of each cell
    _, first = np.unique(key[order], return_index=True)
    chosen = order[first][:m]
    if len(chosen) < m:
        rest = np.setdiff1d(np.arange(len(uv)), chosen)
        chosen = np.concatenate([chosen, rng.choice(rest, m - len(chosen), replace=False)])
    return np.sort(chosen)


def support_grid(uv: Any, domain: Any, *, points_per_cell: float = SUPPORT_POINTS) -> np.ndarray:
    """Parameter cells that hold data: (k, k) bool over ``domain``.

    ``k`` gives about ``points_per_cell`` points a cell on average (2 .. SUPPORT_MAX_CELLS);
    empty cells between occupied ones (gaps of one cell, noise in the sampling) are closed
    by a 3 x 3 morphological closing.

    Args:
        uv: (n, 2) float64 data parameters. domain: (2, 2) ``[[u0, u1], [v0, v1]]``.
    """
    from scipy.ndimage import binary_closing

    pts = check_array(uv, "uv", shape=(None, 2), dtype=np.float64)
    dom = np.asarray(domain, dtype=np.float64)
    k = int(np.clip(round(math.sqrt(len(pts) / points_per_cell)), 2, SUPPORT_MAX_CELLS))
    counts, _, _ = np.histogram2d(pts[:, 0], pts[:, 1], bins=k, range=dom)
    occupied = counts > 0
    padded = np.pad(occupied, 1, mode="edge")  # the domain's border is not a gap
    closed = binary_closing(padded, structure=np.ones((3, 3), dtype=bool))[1:-1, 1:-1]
    return np.asarray(closed | occupied)


def fit_memory(
    n_points: int,
    n_control: tuple[int, int],
    degree: tuple[int, int] = (3, 3),
    max_lm_points: int | None = 5000,
) -> int:
    """Estimated peak bytes of :func:`fit_nurbs` (design matrix and foot points of every point,
    the LM Jacobian on its subset, the sparse LU of the normal equations)."""
    p, q = degree
    nu, nv = n_control
    k = (p + 1) * (q + 1)
    m = n_points if max_lm_points is None else min(n_points, max_lm_points)
    per_point = 64 + 240 * k  # points, parameters, design entries, basis and derivative gathers
    per_lm_point = 600 * k  # Jacobian rows (data, projected), lsmr copies
    lu = 32 * nu * nv * ((p + 1) * min(nu, nv) + q + 1)  # band fill of L and U
    return int(n_points * per_point + m * per_lm_point + lu + 50 * 2**20)


def fit_nurbs(
    data: Mesh | PointCloud | Any,
    *,
    degree: int | tuple[int, int] = 3,
    n_control: int | tuple[int, int] = 8,
    uv: Any = None,
    knots: str = "averaging",
    smoothing: float | None = None,
    support_smoothing: float = SUPPORT_SMOOTHING,
    optimize: bool = True,
    optimize_weights: bool = True,
    optimize_parameters: bool = True,
    optimize_knots: bool = True,
    max_iterations: int = 50,
    weight_constraint: str = "bound",
    min_weight: float = MIN_WEIGHT,
    max_weight: float = MAX_WEIGHT,
    max_lm_points: int | None = 5000,
    seed: int = 0,
) -> NurbsFit:
    """Fit a NURBS surface to a grid, a grid mesh or a cloud (seed 004, eq. 9-15), checked.

    Args:
        data: (r, c, 3) float64 grid of points, a ``Mesh`` or ``PointCloud`` (its vertex / point
            attribute ``grid_index`` is used when present: (n, 2) int64 (row, col), or (n,)
            int64 ``row * w + col`` with ``meta["grid_shape"]``, as ``surface.grid_mesh``
            writes; a complete grid gets chord-length parameters), or (n, 3) float64 points in
            any length unit. Without a grid the points are parameterised over their best plane
            (the smallest rectangle around them there).
        degree: p or (p, q) in 1 .. MAX_DEGREE.
        n_control: control points per direction, nu or (nu, nv).
        uv: (n, 2) float64 parameters to use instead of the automatic parameterisation.
        knots: ``"averaging"`` or ``"uniform"`` (see :func:`fit_bspline`).
        smoothing: relative thin-plate weight everywhere (>= 0); None: 0, or 1e-6 where the
            least squares would be singular.
        support_smoothing: relative thin-plate weight where control points lack data (>= 0,
            see :func:`~meshwright.surface.nurbs.regularization`; 0: plain least squares).
        optimize: run the Levenberg-Marquardt refinement after the linear fit.
        optimize_weights, optimize_parameters, optimize_knots: what LM varies (control points
            always).
        max_iterations: LM budget (residual evaluations a round).
        weight_constraint: ``"bound"`` or the seed's ``"penalty"`` (see :func:`optimize_nurbs`).
        min_weight, max_weight: bounds on the LM weights (unitless).
        max_lm_points: LM runs on a subset of this many points when there are more, spread
            over the parameter domain (None: all; the LM cost grows with the points, the
            linear fit always uses all).
            The residuals and RMS reported are over every point, each at its foot point on
            the refined surface.
        seed: seeds that subset.

    Returns:
        :class:`NurbsFit` with RMS / max before and after LM, the per-iteration cost, the
        support of the data in the parameter domain and the checks (``ok``, ``reasons``).

    Raises:
        TooFewPointsError, DegenerateGeometryError, ValidationError: too few points for the
            control net, collinear points, NaN, degree out of range, ...
    """
    points, auto_uv, unit, how = _data(data)
    p, q = _degrees(degree)
    nu, nv = _pair(n_control, "n_control")
    if len(points) < nu * nv:
        raise TooFewPointsError(
            f"a {nu} x {nv} control net needs at least {nu * nv} points, got {len(points)}"
        )
    if not (math.isfinite(support_smoothing) and support_smoothing >= 0):
        raise ValidationError(
            f"`support_smoothing` must be a finite number >= 0, got {support_smoothing!r}"
        )
    if uv is not None:
        params = check_array(uv, "uv", shape=(len(points), 2), dtype=np.float64)
        how = "given"
    elif auto_uv is not None:
        params = auto_uv
    else:
        params, _ = parameterize_plane(points)
    kw: dict[str, Any] = {
        "degree": (p, q),
        "n_control": (nu, nv),
        "knots": knots,
        "unit": unit,
        "support_smoothing": support_smoothing,
    }
    with progress.status(
        f"NURBS linear least squares: {len(points):,} points, {nu} x {nv} control points"
    ):
        if smoothing is None:
            try:
                used = 0.0
                lin = fit_bspline(points, params, smoothing=0.0, **kw)
            except DegenerateGeometryError:
                used = AUTO_SMOOTHING
                lin = fit_bspline(points, params, smoothing=used, **kw)
        else:
            used = float(smoothing)
            lin = fit_bspline(points, params, smoothing=used, **kw)
    res_lin = surface_residuals(lin, points, params)
    rms_lin, max_lin = float(np.sqrt(np.mean(res_lin**2))), float(res_lin.max())
    progress.debug(f"linear fit: RMS {_length(rms_lin, unit)}, max {_length(max_lin, unit)}")
    common: dict[str, Any] = {
        "parameterization": how,
        "smoothing": used,
        "support_smoothing": float(support_smoothing),
        "unit": unit,
    }
    if not optimize:
        return _checked(
            NurbsFit(
                lin, frozen(np.array(params)), frozen(res_lin), rms_lin, max_lin, rms_lin,
                max_lin, message="LM not run", **common,
            ),
            points,
        )  # fmt: skip
    subset: np.ndarray | None = None
    if max_lm_points is not None:
        if int(max_lm_points) < nu * nv:
            raise ValidationError(
                f"`max_lm_points` must be at least the {nu * nv} control points, "
                f"got {max_lm_points}"
            )
        if len(points) > int(max_lm_points):
            subset = _spread_subset(params, int(max_lm_points), seed)
    opt = optimize_nurbs(
        lin,
        points if subset is None else points[subset],
        params if subset is None else params[subset],
        weights=optimize_weights,
        parameters=optimize_parameters,
        knots=optimize_knots,
        max_iterations=max_iterations,
        weight_constraint=weight_constraint,
        min_weight=min_weight,
        max_weight=max_weight,
        smoothing=used,
        support_smoothing=support_smoothing,
    )
    if subset is None:
        uv_all = np.asarray(opt.uv)
    else:  # foot points of the others, started from the nearest refined point's parameters
        from scipy.spatial import cKDTree

        with progress.status(f"foot points of all {len(points):,} points"):
            _, nearest = cKDTree(points[subset]).query(points, k=1)
            uv_all, _ = project_points(opt.surface, points, np.asarray(opt.uv)[nearest])
            uv_all = np.array(uv_all)
            uv_all[subset] = opt.uv
    res = surface_residuals(opt.surface, points, uv_all)
    fit = NurbsFit(
        opt.surface,
        frozen(uv_all),
        frozen(res),
        float(np.sqrt(np.mean(res**2))),
        float(res.max()),
        rms_lin,
        max_lin,
        opt.history,
        opt.n_iterations,
        message=opt.message,
        **common,
    )
    return _checked(fit, points)


def _checked(fit: NurbsFit, points: np.ndarray) -> NurbsFit:
    """``fit`` with its support, coverage and checks filled in."""
    from dataclasses import replace

    s = fit.surface
    lo, hi = points.min(axis=0), points.max(axis=0)
    diagonal = float(np.linalg.norm(hi - lo))
    support = support_grid(fit.uv, s.domain)
    coverage = net_coverage((s.knots_u, s.degree_u, s.knots_v, s.degree_v), fit.uv)
    from scipy.spatial import cKDTree

    k = min(5, len(points))
    spacing = cKDTree(points).query(points, k=k)[0][:, k - 1]
    median_spacing = float(np.median(spacing))
    spacing = np.minimum(spacing, 2.0 * median_spacing)
    fit = replace(
        fit,
        support=frozen(support),
        coverage=frozen(coverage),
        points=frozen(np.asarray(points)),
        gap=frozen(GAP_FACTOR * spacing + 2.0 * np.asarray(fit.residuals)),
        data_min=frozen(lo),
        data_max=frozen(hi),
        box_margin=max(BOX_MARGIN * diagonal, 2.0 * median_spacing),
    )
    reasons: list[str] = []
    unit = fit.unit
    finite = bool(np.all(np.isfinite(s.control_points)) and np.all(np.isfinite(s.weights)))
    if not finite:
        reasons.append("the fitted control net holds non-finite values")
    excess, far = math.inf, 1.0
    if finite:
        check, dropped = fit._sample(CHECK_SAMPLES, CHECK_SAMPLES, True)
        if check.n_faces == 0:
            reasons.append("no sampled face of the surface lies over the data")
        excess = fit.excess(check.vertices)
        far = dropped / max(1, dropped + check.n_faces)
    fit = replace(fit, box_excess=excess, far_share=far)
    box = fit.box_reason(excess)
    if box is not None and finite:
        reasons.append(box)
    if finite and far > BULGE_LIMIT:
        reasons.append(
            f"{100 * far:.0f} % of the surface over the data's parameter region lies far from "
            f"every data point (more than {GAP_FACTOR:g} point spacings): the surface bulges "
            "between the data; use fewer control points or more smoothing"
        )
    if fit.n_iterations and not fit.rms <= fit.rms_linear * (1 + 1e-9):
        reasons.append(
            f"the Levenberg-Marquardt refinement ended worse than it started: RMS "
            f"{_length(fit.rms_linear, unit)} -> {_length(fit.rms, unit)}"
        )
    if diagonal > 0 and not fit.rms <= RMS_LIMIT * diagonal:
        reasons.append(
            f"the fit RMS {_length(fit.rms, unit)} is {100 * fit.rms / diagonal:.1f} % of the "
            f"data's size ({_length(diagonal, unit)} diagonal): the surface does not follow the "
            "data (too few control points, or data that is not one sheet over its parameters)"
        )
    over = int(np.sum(coverage >= COVERED))
    per_control = len(points) / max(1, over)
    if per_control < MIN_POINTS_PER_CONTROL:
        nu, nv = s.shape
        reasons.append(
            f"the data cannot support the {nu} x {nv} control net: {len(points):,} points for "
            f"{over} control points over data ({per_control:.1f} a control point, fewer than "
            f"{MIN_POINTS_PER_CONTROL:g}), so the surface follows the noise; use fewer control "
            "points"
        )
    for reason in reasons:
        progress.debug(f"NURBS fit check failed: {reason}")
    return replace(fit, ok=not reasons, reasons=tuple(reasons))
