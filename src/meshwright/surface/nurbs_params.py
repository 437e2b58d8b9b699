"""Data parameters for a surface fit: averaged chord length on grids, a plane on clouds.

:func:`parameterize_grid` gives a grid of points the averaged chord-length parameters of
Piegl & Tiller (The NURBS Book, alg. 9.3); :func:`parameterize_plane` projects a cloud onto its
least-squares plane, along the smallest rectangle around it there (or its principal axes).
Used by :func:`meshwright.surface.nurbs_fit.fit_nurbs`. Hand-written (a few numpy lines each;
the rectangle by rotating calipers over scipy's convex hull).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from meshwright.core.checks import check_array
from meshwright.core.errors import DegenerateGeometryError, TooFewPointsError, ValidationError

__all__ = ["parameterize_grid", "parameterize_plane"]


def parameterize_grid(grid: Any, *, method: str = "chord") -> tuple[np.ndarray, np.ndarray]:
    """Parameters of a grid of points: averaged chord length or uniform (alg. 9.3).

    Args:
        grid: (r, c, 3) float64 points, row i / column j, r, c >= 2, any length unit.
        method: ``"chord"`` (chord lengths along each column / row, averaged) or ``"uniform"``.

    Returns:
        ``(u, v)``: (r,) and (c,) float64 increasing parameters from 0 to 1.

    Raises:
        DegenerateGeometryError: all rows (or columns) coincide.
    """
    G = check_array(grid, "grid", shape=(None, None, 3), dtype=np.float64)
    r, c = G.shape[:2]
    if r < 2 or c < 2:
        raise TooFewPointsError(f"a grid needs at least 2 x 2 points, got {r} x {c}")
    if method == "uniform":
        return np.linspace(0.0, 1.0, r), np.linspace(0.0, 1.0, c)
    if method != "chord":
        raise ValidationError(f"`method` must be 'chord' or 'uniform', got {method!r}")

    def along(a: np.ndarray, name: str) -> np.ndarray:  # a: (k, l, 3), parameters along k
        d = np.linalg.norm(np.diff(a, axis=0), axis=2)  # (k - 1, l)
        total = d.sum(axis=0)
        ok = total > 0
        if not ok.any():
            raise DegenerateGeometryError(f"all grid {name} coincide: no chord-length parameters")
        cum = np.vstack([np.zeros((1, int(ok.sum()))), np.cumsum(d[:, ok], axis=0) / total[ok]])
        t = cum.mean(axis=1)
        t[-1] = 1.0
        if np.any(np.diff(t) <= 0):
            raise DegenerateGeometryError(f"two grid {name} coincide everywhere")
        return t

    return along(G, "rows"), along(G.transpose(1, 0, 2), "columns")


def parameterize_plane(
    points: Any, *, rectangle: str = "min_area"
) -> tuple[np.ndarray, np.ndarray]:
    """Project points onto their least-squares plane and scale the in-plane coordinates to [0, 1].

    Args:
        points: (n, 3) float64, any length unit, n >= 3.
        rectangle: how the in-plane axes are turned: ``"min_area"`` (default) along the
            smallest rectangle around the projected points (rotating calipers over their convex
            hull), so that a rectangular patch fills the parameter square; ``"pca"`` along the
            principal axes.

    Returns:
        ``(uv, frame)``: (n, 2) float64 parameters in [0, 1]² and the (3, 3) float64 frame
        (rows: in-plane axes e1, e2 and the plane normal; e1 along the larger spread or the
        rectangle's longer side).

    Raises:
        TooFewPointsError: fewer than 3 points. DegenerateGeometryError: collinear points.
    """
    P = check_array(points, "points", shape=(None, 3), dtype=np.float64)
    if rectangle not in ("min_area", "pca"):
        raise ValidationError(f"`rectangle` must be 'min_area' or 'pca', got {rectangle!r}")
    if len(P) < 3:
        raise TooFewPointsError(f"a plane parameterisation needs 3 points, got {len(P)}")
    d = P - P.mean(axis=0)
    evals, evecs = np.linalg.eigh(np.einsum("ni,nj->ij", d, d, optimize=False))
    frame = evecs[:, ::-1].T.copy()  # largest spread first
    if np.linalg.det(frame) < 0:
        frame[2] *= -1
    if evals[1] <= 1e-14 * max(evals[2], np.finfo(float).tiny):
        raise DegenerateGeometryError(
            "the points are collinear: no plane to parameterise them over"
        )
    xy = np.einsum("ni,ji->nj", d, frame[:2], optimize=False)
    if rectangle == "min_area":
        angle = _min_area_angle(xy)
        c, s = np.cos(angle), np.sin(angle)
        frame[:2] = np.array([[c, s], [-s, c]]) @ frame[:2]
        xy = np.einsum("ni,ji->nj", d, frame[:2], optimize=False)
        if np.ptp(xy[:, 1]) > np.ptp(xy[:, 0]):  # e1 along the longer side, right-handed
            frame[:2] = np.array([[0.0, 1.0], [-1.0, 0.0]]) @ frame[:2]
            xy = np.einsum("ni,ji->nj", d, frame[:2], optimize=False)
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    return (xy - lo) / (hi - lo), frame


def _min_area_angle(xy: np.ndarray) -> float:
    """Rotation (radians) of the smallest-area rectangle around 2D points: one of its sides
    lies along an edge of their convex hull (Freeman & Shapira 1975)."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = xy[ConvexHull(xy).vertices]
    except (QhullError, ValueError):  # (nearly) collinear in the plane: keep the PCA axes
        return 0.0
    edges = np.diff(np.vstack([hull, hull[:1]]), axis=0)
    angles = np.unique(np.mod(np.arctan2(edges[:, 1], edges[:, 0]), np.pi / 2))
    c, s = np.cos(angles), np.sin(angles)
    x = hull[:, 0, None] * c + hull[:, 1, None] * s  # (hull, angles)
    y = -hull[:, 0, None] * s + hull[:, 1, None] * c
    area = np.ptp(x, axis=0) * np.ptp(y, axis=0)
    return float(angles[int(np.argmin(area))])
