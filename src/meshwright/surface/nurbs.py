"""NURBS surface fitting (seed 004, section 4, eq. 9-15).

The surface class, evaluation, foot-point projection, sampling and JSON live in
:mod:`meshwright.surface.bspline` and are re-exported here; the whole fit from data is
:func:`meshwright.surface.nurbs_fit.fit_nurbs`. It has three steps:

1. **Parameterisation**: a grid ``(r, c, 3)`` (or a complete grid mesh of
   ``surface.grid_mesh``: ``grid_index`` + ``meta["grid_shape"]``) gets averaged chord-length
   parameters (Piegl & Tiller, The NURBS Book, alg. 9.3); an incomplete grid mesh its (row, col)
   scaled to [0, 1]²; any other cloud is projected onto its PCA plane, along the smallest
   rectangle around it there, scaled to [0, 1]².
2. **Linear least squares** for the control points, weights 1 (a B-spline), knots by averaging
   (every span holds data, Piegl & Tiller eq. 9.68-9.69) or uniform; sparse normal equations
   solved by ``scipy.sparse.linalg.splu``. Control points whose basis lies where there is no
   data (the corners of a silhouette, a patch on a tilted plane) are held by a thin-plate
   penalty on the control net (:func:`regularization`, the P-spline / thin-plate smoothing of
   surface-fitting libraries), weighted by each control point's lack of data
   (:func:`net_coverage`) so that well-covered regions are not biased; without it the bun000
   grid's net went hundreds of metres away.
3. **Levenberg-Marquardt** over eq. 9 (control points, weights, interior knots, with the data
   parameters corrected to their foot points inside every evaluation; knots ordered by the
   penalty of eq. 13-15): :func:`optimize_nurbs`, in :mod:`meshwright.surface.nurbs_lm`.

This module holds the linear fit of step 2; the thin-plate support (:func:`regularization`,
:func:`net_coverage`, :func:`thin_plate_operator`) is in :mod:`meshwright.surface.nurbs_support`,
the refinement in :mod:`meshwright.surface.nurbs_lm`, the parameterisations in
:mod:`meshwright.surface.nurbs_params`; all are re-exported here.

Hand-written: parameterisations, knot placement, the sparse Jacobian and the penalty rows (no
maintained library fits NURBS so; geomdl's ``approximate_surface`` is a pure-Python B-spline
least squares on full grids, without weights, knots or LM).

CAD exchange: IGES/STEP are not written. geomdl exports json/obj/stl/off/vtk only, pythonocc is
not on PyPI, steputils is unmaintained; the maintained writer, ``cadquery-ocp`` (OpenCASCADE,
several hundred MB), is too heavy for one export. Control net, weights and knots go to JSON
(:func:`surface_to_json`), the shape to a sampled mesh.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.sparse.linalg import splu

from meshwright.core.checks import check_array
from meshwright.core.errors import (
    DegenerateGeometryError,
    TooFewPointsError,
    ValidationError,
)
from meshwright.surface.bspline import (
    JSON_FORMAT,
    NurbsSurface,
    averaging_knots,
    check_degree,
    clamped_uniform_knots,
    evaluate,
    parameterize_grid,
    parameterize_plane,
    project_points,
    read_surface_json,
    sample_mesh,
    surface_from_dict,
    surface_from_json,
    surface_to_dict,
    surface_to_json,
    write_surface_json,
)
from meshwright.surface.nurbs_lm import (
    KNOT_PENALTY,
    MAX_WEIGHT,
    MIN_WEIGHT,
    POINT_MARGIN,
    TANGENT_WEIGHT,
    NurbsOptimization,
    optimize_nurbs,
)
from meshwright.surface.nurbs_support import (
    COVERAGE_POINTS,
    COVERAGE_SHARE,
    SUPPORT_SMOOTHING,
    design_matrix,
    net_coverage,
    regularization,
    thin_plate_operator,
)

__all__ = [
    "AUTO_SMOOTHING",
    "COVERAGE_POINTS",
    "COVERAGE_SHARE",
    "JSON_FORMAT",
    "KNOT_PENALTY",
    "MAX_WEIGHT",
    "MIN_WEIGHT",
    "POINT_MARGIN",
    "SUPPORT_SMOOTHING",
    "TANGENT_WEIGHT",
    "NurbsOptimization",
    "fit_bspline",
    "net_coverage",
    "optimize_nurbs",
    "parameterize_grid",
    "parameterize_plane",
    "project_points",
    "read_surface_json",
    "regularization",
    "sample_mesh",
    "surface_from_dict",
    "surface_from_json",
    "surface_residuals",
    "surface_to_dict",
    "surface_to_json",
    "thin_plate_operator",
    "write_surface_json",
]

# Relative regularisation tried when the plain least squares is singular (empty knot spans).
AUTO_SMOOTHING = 1e-6


def _degrees(degree: int | tuple[int, int]) -> tuple[int, int]:
    if isinstance(degree, tuple | list):
        if len(degree) != 2:
            raise ValidationError(f"`degree` must be an int or a pair (p, q), got {degree!r}")
        return check_degree(degree[0], "degree"), check_degree(degree[1], "degree")
    p = check_degree(degree, "degree")
    return p, p


def _pair(value: int | tuple[int, int], name: str) -> tuple[int, int]:
    pair = tuple(value) if isinstance(value, tuple | list) else (value, value)
    if len(pair) != 2 or any(
        isinstance(v, bool) or not isinstance(v, int | np.integer) for v in pair
    ):
        raise ValidationError(f"`{name}` must be an int or a pair of ints, got {value!r}")
    return int(pair[0]), int(pair[1])


def fit_bspline(
    points: Any,
    uv: Any,
    *,
    degree: int | tuple[int, int] = 3,
    n_control: int | tuple[int, int] = 8,
    knots: str | tuple[Any, Any] = "averaging",
    smoothing: float = 0.0,
    support_smoothing: float = 0.0,
    unit: str | None = None,
) -> NurbsSurface:
    """Linear least-squares B-spline surface (weights 1) through points with given parameters.

    Minimises ``sum_k |S(u_k, v_k) - M_k|² + |R P|²``, ``R`` the weighted thin-plate rows of
    :func:`regularization`: ``smoothing`` everywhere and ``support_smoothing`` where the
    control points' basis functions lie over parameter regions without data (both relative to
    the mean diagonal of the normal matrix).

    Args:
        points: (n, 3) float64 data points M_k, in ``unit``.
        uv: (n, 2) float64 data parameters (u_k, v_k).
        degree: p or (p, q), each 1 .. MAX_DEGREE.
        n_control: control points per direction, nu or (nu, nv), each >= degree + 1.
        knots: ``"averaging"`` (data-driven, Piegl & Tiller 9.68), ``"uniform"`` (clamped on the
            parameter range) or a pair of knot vectors.
        smoothing: relative weight (>= 0, unitless) of the thin-plate penalty everywhere.
        support_smoothing: relative weight (>= 0, unitless) of the thin-plate penalty on the
            control points in proportion to their lack of data (:func:`net_coverage`); 1 makes
            a control point without data as stiff as a typical one with data.
        unit: length unit stored on the surface.

    Returns:
        the fitted :class:`NurbsSurface` (all weights 1).

    Raises:
        TooFewPointsError: fewer points than control points.
        DegenerateGeometryError: the system is singular (knot spans without data).
    """
    M = check_array(points, "points", shape=(None, 3), dtype=np.float64)
    uvk = check_array(uv, "uv", shape=(len(M), 2), dtype=np.float64)
    p, q = _degrees(degree)
    nu, nv = _pair(n_control, "n_control")
    for n, d in ((nu, p), (nv, q)):
        if n < d + 1:
            raise ValidationError(f"degree {d} needs at least {d + 1} control points, got {n}")
    if len(M) < nu * nv:
        raise TooFewPointsError(
            f"a {nu} x {nv} control net needs at least {nu * nv} points, got {len(M)}"
        )
    for name, value in (("smoothing", smoothing), ("support_smoothing", support_smoothing)):
        if not (math.isfinite(value) and value >= 0):
            raise ValidationError(f"`{name}` must be a finite number >= 0, got {value!r}")
    if isinstance(knots, str):
        if knots == "averaging":
            ku, kv = averaging_knots(uvk[:, 0], nu, p), averaging_knots(uvk[:, 1], nv, q)
        elif knots == "uniform":
            lo, hi = uvk.min(axis=0), uvk.max(axis=0)
            if np.any(hi <= lo):
                raise DegenerateGeometryError("the parameters span no area (all u or v equal)")
            ku = lo[0] + (hi[0] - lo[0]) * clamped_uniform_knots(nu, p)
            kv = lo[1] + (hi[1] - lo[1]) * clamped_uniform_knots(nv, q)
        else:
            raise ValidationError(
                f"`knots` must be 'averaging', 'uniform' or a pair of vectors, got {knots!r}"
            )
    else:
        ku, kv = (np.asarray(k, dtype=np.float64) for k in knots)
    # validate the knots through a provisional surface (also checks the domain)
    NurbsSurface(np.zeros((nu, nv, 3)), np.ones((nu, nv)), ku, kv, p, q)
    A = design_matrix((ku, p, kv, q), uvk)
    N = (A.T @ A).tocsc()
    rhs = A.T @ M
    R = regularization(
        (ku, p, kv, q), uvk, smoothing=smoothing, support_smoothing=support_smoothing, design=A
    )
    if R is not None:
        N = (N + R.T @ R).tocsc()
    try:
        lu = splu(N)
        ctrl = lu.solve(np.asarray(rhs))
    except RuntimeError as exc:  # "Factor is exactly singular"
        raise DegenerateGeometryError(
            f"the least-squares system for the {nu} x {nv} control net is singular ({exc}): "
            "some knot spans hold no data; use fewer control points, 'averaging' knots, "
            "smoothing > 0 or support_smoothing > 0"
        ) from None
    if not np.all(np.isfinite(ctrl)):
        raise DegenerateGeometryError(
            "the least-squares system is numerically singular; use fewer control points"
        )
    return NurbsSurface(ctrl.reshape(nu, nv, 3), np.ones((nu, nv)), ku, kv, p, q, unit)


def surface_residuals(surface: NurbsSurface, points: Any, uv: Any) -> np.ndarray:
    """(n,) float64 distances ``|S(u_k, v_k) - M_k|`` (eq. 9), in the points' unit."""
    M = check_array(points, "points", shape=(None, 3), dtype=np.float64)
    uvk = check_array(uv, "uv", shape=(len(M), 2), dtype=np.float64)
    return np.linalg.norm(evaluate(surface, uvk) - M, axis=1)
