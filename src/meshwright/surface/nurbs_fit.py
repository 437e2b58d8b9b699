"""``fit_nurbs``: seed 004's NURBS fit of a grid, a grid mesh or a cloud, end to end.

Parameterise the data (grid indices or chord length for grids, the best-fit plane for clouds),
solve the linear B-spline least squares (:func:`meshwright.surface.nurbs.fit_bspline`), then
refine control points, weights, knots and foot points by Levenberg-Marquardt
(:func:`meshwright.surface.nurbs.optimize_nurbs`) on a subset spread over the domain, and
report the residuals of every point.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from meshwright.core.checks import check_array, frozen
from meshwright.core.errors import DegenerateGeometryError, TooFewPointsError, ValidationError
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.surface.bspline import (
    NurbsSurface,
    parameterize_grid,
    parameterize_plane,
    project_points,
)
from meshwright.surface.nurbs import (
    AUTO_SMOOTHING,
    _degrees,
    _pair,
    fit_bspline,
    optimize_nurbs,
    surface_residuals,
)


@dataclass(frozen=True)
class NurbsFit:
    """Result of :func:`fit_nurbs`: surface, parameters and residual statistics.

    Attributes:
        surface: the fitted surface.
        uv: (n, 2) float64 final data parameters.
        residuals: (n,) float64 distances ``|S(u_k, v_k) - M_k|`` in ``unit``.
        rms, max_error: RMS and maximum of ``residuals`` (after LM if it ran).
        rms_linear, max_linear: the same after the linear B-spline fit (before LM).
        history: LM cost per iteration (empty without LM). n_iterations: LM iterations.
        parameterization: ``"given"``, ``"grid"``, ``"grid_index"`` or ``"plane"``.
        smoothing: the regularisation actually used by the linear fit.
        message: LM status text (or why it did not run). unit: length unit or None.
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
            "rms_before_lm": self.rms_linear,
            "max_before_lm": self.max_linear,
            "rms": self.rms,
            "max": self.max_error,
            "lm_iterations": self.n_iterations,
            "lm_cost_history": list(self.history),
            "lm_message": self.message,
            "is_rational": self.surface.is_rational,
        }


def _grid_uv(G: np.ndarray) -> np.ndarray:
    u, v = parameterize_grid(G)
    uu, vv = np.meshgrid(u, v, indexing="ij")
    return np.column_stack([uu.ravel(), vv.ravel()])


def _mesh_grid(mesh: Mesh) -> tuple[np.ndarray | None, str]:
    """Parameters from a grid mesh's ``grid_index``: (n, 2) (row, col), or (n,) flat
    ``row * w + col`` with ``meta["grid_shape"] = (h, w)`` (``surface.grid_mesh``)."""
    gi = mesh.vertex_attributes.get("grid_index")
    if gi is None:
        return None, "plane"
    idx = np.asarray(gi)
    shape = mesh.meta.get("grid_shape")
    if idx.ndim == 1 and shape is not None and len(shape) == 2:
        h, w = int(shape[0]), int(shape[1])
        if len(idx) == h * w and np.array_equal(idx, np.arange(h * w)) and min(h, w) >= 2:
            return _grid_uv(np.asarray(mesh.vertices).reshape(h, w, 3)), "grid"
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
        uv, how = _mesh_grid(data)
        return np.asarray(data.vertices), uv, data.unit, how
    if isinstance(data, PointCloud):
        return np.asarray(data.points), None, data.unit, "plane"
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


def fit_nurbs(
    data: Mesh | PointCloud | Any,
    *,
    degree: int | tuple[int, int] = 3,
    n_control: int | tuple[int, int] = 8,
    uv: Any = None,
    knots: str = "averaging",
    smoothing: float | None = None,
    optimize: bool = True,
    optimize_weights: bool = True,
    optimize_parameters: bool = True,
    optimize_knots: bool = True,
    max_iterations: int = 50,
    weight_constraint: str = "bound",
    max_lm_points: int | None = 5000,
    seed: int = 0,
) -> NurbsFit:
    """Fit a NURBS surface to a grid, a grid mesh or a cloud (seed 004, eq. 9-15).

    Args:
        data: (r, c, 3) float64 grid of points, a ``Mesh`` (its vertex attribute
            ``grid_index`` is used when present: (n, 2) int64 (row, col), or (n,) int64
            ``row * w + col`` with ``meta["grid_shape"]``, as ``surface.grid_mesh`` writes; a
            complete grid gets chord-length parameters), a ``PointCloud``, or (n, 3) float64
            points in any length unit.
        degree: p or (p, q) in 1 .. MAX_DEGREE.
        n_control: control points per direction, nu or (nu, nv).
        uv: (n, 2) float64 parameters to use instead of the automatic parameterisation.
        knots: ``"averaging"`` or ``"uniform"`` (see :func:`fit_bspline`).
        smoothing: relative control-net regularisation (>= 0); None tries 0 and falls back to
            1e-6 when some knot spans hold no data.
        optimize: run the Levenberg-Marquardt refinement after the linear fit.
        optimize_weights, optimize_parameters, optimize_knots: what LM varies (control points
            always).
        max_iterations: LM budget (residual evaluations a round).
        weight_constraint: ``"bound"`` or the seed's ``"penalty"`` (see :func:`optimize_nurbs`).
        max_lm_points: LM runs on a subset of this many points when there are more, spread
            over the parameter domain (None: all; the LM cost grows with the points, the
            linear fit always uses all).
            The residuals and RMS reported are over every point, each at its foot point on
            the refined surface.
        seed: seeds that subset.

    Returns:
        :class:`NurbsFit` with RMS / max before and after LM and the per-iteration cost.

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
    if uv is not None:
        params = check_array(uv, "uv", shape=(len(points), 2), dtype=np.float64)
        how = "given"
    elif auto_uv is not None:
        params = auto_uv
    else:
        params, _ = parameterize_plane(points)
    kw: dict[str, Any] = {"degree": (p, q), "n_control": (nu, nv), "knots": knots, "unit": unit}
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
    if not optimize:
        return NurbsFit(
            lin, frozen(np.array(params)), frozen(res_lin), rms_lin, max_lin, rms_lin, max_lin,
            parameterization=how, smoothing=used, message="LM not run", unit=unit,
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
    )
    if subset is None:
        uv_all = np.asarray(opt.uv)
    else:  # foot points of the others, started from the nearest refined point's parameters
        from scipy.spatial import cKDTree

        _, nearest = cKDTree(points[subset]).query(points, k=1)
        uv_all, _ = project_points(opt.surface, points, np.asarray(opt.uv)[nearest])
        uv_all = np.array(uv_all)
        uv_all[subset] = opt.uv
    res = surface_residuals(opt.surface, points, uv_all)
    return NurbsFit(
        opt.surface,
        frozen(uv_all),
        frozen(res),
        float(np.sqrt(np.mean(res**2))),
        float(res.max()),
        rms_lin,
        max_lin,
        opt.history,
        opt.n_iterations,
        how,
        used,
        opt.message,
        unit,
    )
