"""Tensor-product B-spline / NURBS surfaces: the surface, evaluation, foot points, sampling, JSON.

Seed 004 (section 4, eq. 6-8) defines the surface

    S(u, v) = sum_ij N_i,p(u) N_j,q(v) W_ij D_ij / sum_ij N_i,p(u) N_j,q(v) W_ij

with B-spline basis functions ``N`` of degrees ``(p, q)`` over non-decreasing knot vectors
``U``, ``V``, control points ``D`` (the control net) and positive weights ``W``. With all
weights equal it is a plain (polynomial) B-spline surface.

The knots and basis functions are in :mod:`meshwright.surface.bspline_basis`, the data
parameterisations (chord length, plane) in :mod:`meshwright.surface.nurbs_params`; both are
re-exported here. Hand-written here: the rational quotient rule, the foot-point projection
(vectorised Gauss-Newton), the separable grid sampling and the JSON layout of a surface (floats
written with ``repr``, so a round trip is exact). geomdl does the same evaluation in pure Python
(slow for large grids).
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from meshwright.core.atomic import write_text_atomic
from meshwright.core.checks import check_array, frozen
from meshwright.core.errors import FormatError, ValidationError
from meshwright.core.mesh import Mesh
from meshwright.surface.bspline_basis import (
    MAX_DEGREE,
    TensorBasis,
    averaging_knots,
    basis_functions,
    basis_matrix,
    check_degree,
    check_knots,
    clamped_uniform_knots,
    tensor_basis,
)
from meshwright.surface.nurbs_params import parameterize_grid, parameterize_plane

__all__ = [
    "JSON_FORMAT",
    "MAX_DEGREE",
    "NurbsSurface",
    "TensorBasis",
    "averaging_knots",
    "basis_functions",
    "basis_matrix",
    "check_degree",
    "check_knots",
    "clamped_uniform_knots",
    "evaluate",
    "evaluate_derivatives",
    "parameterize_grid",
    "parameterize_plane",
    "project_points",
    "read_surface_json",
    "sample_memory",
    "sample_mesh",
    "surface_from_dict",
    "surface_from_json",
    "surface_to_dict",
    "surface_to_json",
    "tensor_basis",
    "write_surface_json",
]

JSON_FORMAT = "meshwright.nurbs_surface"


@dataclass(frozen=True, eq=False)
class NurbsSurface:
    """A tensor-product NURBS surface (seed 004, eq. 6).

    Attributes:
        control_points: (nu, nv, 3) float64 control net D_ij, in ``unit``.
        weights: (nu, nv) float64 positive weights W_ij (all ones: a polynomial B-spline).
        knots_u: (nu + degree_u + 1,) float64 non-decreasing knot vector U.
        knots_v: (nv + degree_v + 1,) float64 non-decreasing knot vector V.
        degree_u, degree_v: degrees p, q in 1 .. MAX_DEGREE.
        unit: length unit of the control points, or None.
    """

    control_points: np.ndarray
    weights: np.ndarray
    knots_u: np.ndarray
    knots_v: np.ndarray
    degree_u: int = 3
    degree_v: int = 3
    unit: str | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        p = check_degree(self.degree_u, "degree_u")
        q = check_degree(self.degree_v, "degree_v")
        P = check_array(self.control_points, "control_points", shape=(None, None, 3), dtype=float)
        nu, nv = P.shape[:2]
        W = check_array(self.weights, "weights", shape=(nu, nv), dtype=np.float64)
        if W.size and W.min() <= 0:
            raise ValidationError(f"`weights` must be > 0, got a minimum of {W.min()}")
        set_(self, "degree_u", p)
        set_(self, "degree_v", q)
        set_(self, "control_points", P)
        set_(self, "weights", W)
        set_(self, "knots_u", check_knots(self.knots_u, p, nu, "knots_u"))
        set_(self, "knots_v", check_knots(self.knots_v, q, nv, "knots_v"))

    @classmethod
    def bspline(
        cls,
        control_points: Any,
        *,
        degree: tuple[int, int] = (3, 3),
        knots: tuple[Any, Any] | None = None,
        unit: str | None = None,
    ) -> NurbsSurface:
        """A polynomial B-spline surface (all weights 1).

        Args:
            control_points: (nu, nv, 3) float64 control net, in ``unit``.
            degree: (p, q), each 1 .. MAX_DEGREE.
            knots: (U, V) knot vectors of lengths nu + p + 1 and nv + q + 1; clamped uniform
                on [0, 1] when None.
            unit: length unit of the control points.
        """
        P = check_array(control_points, "control_points", shape=(None, None, 3), dtype=float)
        nu, nv = P.shape[:2]
        p, q = check_degree(degree[0], "degree_u"), check_degree(degree[1], "degree_v")
        ku, kv = (
            (clamped_uniform_knots(nu, p), clamped_uniform_knots(nv, q)) if knots is None else knots
        )
        return cls(P, np.ones((nu, nv)), ku, kv, p, q, unit)

    @property
    def shape(self) -> tuple[int, int]:
        """(nu, nv): control points in the u and v directions."""
        return int(self.control_points.shape[0]), int(self.control_points.shape[1])

    @property
    def domain(self) -> np.ndarray:
        """(2, 2) float64 ``[[u_min, u_max], [v_min, v_max]]`` parameter domain."""
        nu, nv = self.shape
        p, q = self.degree_u, self.degree_v
        return np.array(
            [[self.knots_u[p], self.knots_u[nu]], [self.knots_v[q], self.knots_v[nv]]],
            dtype=np.float64,
        )

    @property
    def is_rational(self) -> bool:
        """Whether the weights differ (a true NURBS rather than a B-spline)."""
        return bool(np.ptp(self.weights) > 0)

    def homogeneous(self) -> np.ndarray:
        """(nu * nv, 4) float64 weighted control points ``(W D, W)``, row-major (i, j)."""
        w = self.weights.reshape(-1, 1)
        return np.hstack([self.control_points.reshape(-1, 3) * w, w])

    def __repr__(self) -> str:
        nu, nv = self.shape
        kind = "NURBS" if self.is_rational else "B-spline"
        unit = f", unit={self.unit!r}" if self.unit else ""
        return (
            f"NurbsSurface({kind}, degree=({self.degree_u}, {self.degree_v}), "
            f"control=({nu}, {nv}){unit})"
        )


def _basis(surface: NurbsSurface, uv: Any, derivatives: bool) -> TensorBasis:
    return tensor_basis(
        surface.knots_u,
        surface.degree_u,
        surface.knots_v,
        surface.degree_v,
        uv,
        derivatives=derivatives,
    )


def _combine(Pw: np.ndarray, index: np.ndarray, coef: np.ndarray) -> np.ndarray:
    return np.einsum("nk,nkc->nc", coef, Pw[index], optimize=False)


def evaluate(surface: NurbsSurface, uv: Any) -> np.ndarray:
    """Points S(u, v) of the surface (seed 004, eq. 6).

    Args:
        surface: the NURBS surface.
        uv: (N, 2) float64 parameter pairs inside ``surface.domain``.

    Returns:
        (N, 3) float64 points in ``surface.unit``.
    """
    tb = _basis(surface, uv, False)
    H = _combine(surface.homogeneous(), tb.index, tb.values)
    return H[:, :3] / H[:, 3:]


def evaluate_derivatives(
    surface: NurbsSurface, uv: Any
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points and first partial derivatives of the surface (rational quotient rule).

    Args:
        surface: the NURBS surface.
        uv: (N, 2) float64 parameter pairs inside ``surface.domain``.

    Returns:
        ``(S, S_u, S_v)``: three (N, 3) float64 arrays; ``S`` in ``surface.unit``, the
        derivatives in unit per parameter unit.
    """
    tb = _basis(surface, uv, True)
    assert tb.du is not None and tb.dv is not None
    Pw = surface.homogeneous()
    H = _combine(Pw, tb.index, tb.values)
    Hu = _combine(Pw, tb.index, tb.du)
    Hv = _combine(Pw, tb.index, tb.dv)
    W = H[:, 3:]
    S = H[:, :3] / W
    Su = (Hu[:, :3] - Hu[:, 3:] * S) / W
    Sv = (Hv[:, :3] - Hv[:, 3:] * S) / W
    return S, Su, Sv


def project_points(
    surface: NurbsSurface, points: Any, uv: Any, *, iterations: int = 10
) -> tuple[np.ndarray, np.ndarray]:
    """Parameter correction: move each (u_k, v_k) to the foot point of M_k on the surface.

    Vectorised Gauss-Newton on ``|S(u, v) - M_k|²`` per point, clipped to the domain; a step is
    kept only where it lowers that point's distance.

    Args:
        surface: the surface. points: (n, 3) float64 in its unit.
        uv: (n, 2) float64 starting parameters inside the domain.
        iterations: Gauss-Newton steps (>= 1).

    Returns:
        ``(uv, distances)``: (n, 2) float64 corrected parameters and (n,) float64 distances.
    """
    M = check_array(points, "points", shape=(None, 3), dtype=np.float64)
    cur = np.array(check_array(uv, "uv", shape=(len(M), 2), dtype=np.float64))
    dom = surface.domain
    cur = np.clip(cur, dom[:, 0], dom[:, 1])
    S = evaluate(surface, cur)
    dist = np.linalg.norm(S - M, axis=1)
    active = np.arange(len(M))
    tiny = 1e-15 * float(np.max(dom[:, 1] - dom[:, 0]))
    for _ in range(max(1, int(iterations))):
        S, Su, Sv = evaluate_derivatives(surface, cur[active])
        d = S - M[active]
        g = np.column_stack([np.einsum("ij,ij->i", Su, d), np.einsum("ij,ij->i", Sv, d)])
        a = np.einsum("ij,ij->i", Su, Su)
        b = np.einsum("ij,ij->i", Su, Sv)
        c = np.einsum("ij,ij->i", Sv, Sv)
        det = a * c - b * b
        ok = det > 1e-14 * np.maximum(a * c, np.finfo(float).tiny)
        safe = np.where(ok, det, 1.0)
        step = -np.column_stack([(c * g[:, 0] - b * g[:, 1]), (a * g[:, 1] - b * g[:, 0])])
        step = np.where(ok[:, None], step / safe[:, None], 0.0)
        trial = np.clip(cur[active] + step, dom[:, 0], dom[:, 1])
        new = np.linalg.norm(evaluate(surface, trial) - M[active], axis=1)
        better = new < dist[active]
        moved = better & (np.abs(trial - cur[active]).max(axis=1) > tiny)
        cur[active[better]] = trial[better]
        dist[active[better]] = new[better]
        active = active[moved]  # converged or stuck points stop here
        if len(active) == 0:
            break
    return frozen(cur), frozen(dist)


# --------------------------------------------------------------------------- sampling


# Samples evaluated at a time: bounds the temporaries of the separable grid evaluation.
SAMPLE_CHUNK = 65_536
# Bytes a sample holds until the sampled mesh is written: vertex, normal, uv and index arrays
# (about 130 B), two faces (48 B) and the writer's copies (about 100 B); measured 280 B.
SAMPLE_BYTES = 320


def sample_memory(nu: int, nv: int, n_control: tuple[int, int] = (8, 8)) -> int:
    """Estimated peak bytes of :func:`sample_mesh` with ``nu x nv`` samples on a net of
    ``n_control`` control points (and of writing the mesh)."""
    nu, nv = int(nu), int(nv)
    dense_bases = 16 * (nu * int(n_control[0]) + nv * int(n_control[1]))  # values, derivatives
    nets = 64 * int(n_control[0]) * nv  # the two (control_u, nv, 4) partial products
    return nu * nv * SAMPLE_BYTES + dense_bases + nets + SAMPLE_CHUNK * 200


def sample_mesh(surface: NurbsSurface, nu: int = 50, nv: int = 50, *, cells: Any = None) -> Mesh:
    """Triangulate the surface on a regular ``nu x nv`` parameter grid.

    Args:
        surface: the surface. nu, nv: samples along u and v (each >= 2).
        cells: optional (nu - 1, nv - 1) bool mask of the parameter cells to keep (a trimmed
            surface: the faces of the other cells are dropped, and the vertices only they
            used); None keeps all.

    Returns:
        Mesh of ``nu * nv`` vertices (in ``surface.unit``) and ``2 (nu - 1)(nv - 1)`` faces
        (fewer with ``cells``), oriented along ``S_u x S_v``; vertex normals from that cross
        product (zero where it vanishes); vertex attribute ``uv`` ((n, 2) float64 parameters).
        The grid is evaluated separably (``Bu Pw Bvᵀ``), ``SAMPLE_CHUNK`` samples at a time.
    """
    for name, value in (("nu", nu), ("nv", nv)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 2:
            raise ValidationError(f"`{name}` must be an int >= 2, got {value!r}")
    nu, nv = int(nu), int(nv)
    keep = None
    if cells is not None:
        keep = check_array(cells, "cells", shape=(nu - 1, nv - 1), dtype=bool).ravel()
    dom = surface.domain
    u = np.linspace(dom[0, 0], dom[0, 1], nu)
    v = np.linspace(dom[1, 0], dom[1, 1], nv)
    idx = np.arange(nu * nv).reshape(nu, nv)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, d = idx[:-1, 1:].ravel(), idx[1:, 1:].ravel()
    if keep is not None:
        a, b, c, d = a[keep], b[keep], c[keep], d[keep]
    faces = np.concatenate([np.column_stack([a, b, c]), np.column_stack([b, d, c])])
    used = np.unique(faces) if keep is not None else np.arange(nu * nv)
    if keep is not None:
        remap = np.full(nu * nv, -1, dtype=np.int64)
        remap[used] = np.arange(len(used))
        faces = remap[faces]
    uv = np.column_stack([u[used // nv], v[used % nv]])
    S = np.empty((len(used), 3))
    nrm = np.empty((len(used), 3))
    # separable evaluation on the grid: H = Bu Pw Bv^T per homogeneous coordinate, by row chunks
    Bu = basis_matrix(surface.knots_u, surface.degree_u, u).toarray()
    dBu = basis_matrix(surface.knots_u, surface.degree_u, u, derivative=1).toarray()
    Bv = basis_matrix(surface.knots_v, surface.degree_v, v).toarray()
    dBv = basis_matrix(surface.knots_v, surface.degree_v, v, derivative=1).toarray()
    Pw = surface.homogeneous().reshape(*surface.shape, 4)
    PBv = np.einsum("abc,jb->ajc", Pw, Bv, optimize=False)  # (nu_ctrl, nv, 4)
    PdBv = np.einsum("abc,jb->ajc", Pw, dBv, optimize=False)
    rows = max(1, SAMPLE_CHUNK // nv)
    for i0 in range(0, nu, rows):
        lo, hi = np.searchsorted(used, [i0 * nv, min(nu, i0 + rows) * nv])
        if hi == lo:
            continue
        sel = used[lo:hi] - i0 * nv
        H = np.einsum("ia,ajc->ijc", Bu[i0 : i0 + rows], PBv, optimize=False).reshape(-1, 4)[sel]
        Hu = np.einsum("ia,ajc->ijc", dBu[i0 : i0 + rows], PBv, optimize=False)
        Hv = np.einsum("ia,ajc->ijc", Bu[i0 : i0 + rows], PdBv, optimize=False)
        Hu, Hv = Hu.reshape(-1, 4)[sel], Hv.reshape(-1, 4)[sel]
        W = H[:, 3:]
        point = H[:, :3] / W
        Su = (Hu[:, :3] - Hu[:, 3:] * point) / W
        Sv = (Hv[:, :3] - Hv[:, 3:] * point) / W
        cross = np.cross(Su, Sv)
        length = np.linalg.norm(cross, axis=1, keepdims=True)
        S[lo:hi] = point
        nrm[lo:hi] = np.divide(cross, length, out=np.zeros_like(cross), where=length > 0)
    return Mesh(
        S, faces.astype(np.int64), vertex_normals=nrm, vertex_attributes={"uv": uv},
        unit=surface.unit,
    )  # fmt: skip


# --------------------------------------------------------------------------- JSON exchange


def surface_to_dict(surface: NurbsSurface) -> dict[str, Any]:
    """Plain-JSON dict: format tag, degrees, counts, knots, control points, weights, unit."""
    nu, nv = surface.shape
    return {
        "format": JSON_FORMAT,
        "version": 1,
        "degree": [surface.degree_u, surface.degree_v],
        "n_control": [nu, nv],
        "knots_u": surface.knots_u.tolist(),
        "knots_v": surface.knots_v.tolist(),
        "control_points": surface.control_points.tolist(),
        "weights": surface.weights.tolist(),
        "unit": surface.unit,
    }


def surface_from_dict(obj: Any, *, path: str | os.PathLike[str] | None = None) -> NurbsSurface:
    """Rebuild a surface from :func:`surface_to_dict` output.

    Raises:
        FormatError: (with ``path``) a missing key, wrong format tag or inconsistent arrays.
    """
    if not isinstance(obj, Mapping):
        raise FormatError(
            f"a NURBS surface must be a JSON object, got {type(obj).__name__}", path=path
        )
    if obj.get("format") != JSON_FORMAT:
        raise FormatError(
            f"not a meshwright NURBS surface (format {obj.get('format')!r}, expected "
            f"{JSON_FORMAT!r})",
            path=path,
        )
    missing = [
        k for k in ("degree", "knots_u", "knots_v", "control_points", "weights") if k not in obj
    ]
    if missing:
        raise FormatError(f"NURBS surface misses the keys {missing}", path=path)
    unit = obj.get("unit")
    if unit is not None and not isinstance(unit, str):
        raise FormatError(f"`unit` must be a string or null, got {unit!r}", path=path)
    try:
        degree = obj["degree"]
        if not isinstance(degree, list) or len(degree) != 2:
            raise ValidationError(f"`degree` must be a list [p, q], got {degree!r}")
        return NurbsSurface(
            np.asarray(obj["control_points"], dtype=np.float64),
            np.asarray(obj["weights"], dtype=np.float64),
            np.asarray(obj["knots_u"], dtype=np.float64),
            np.asarray(obj["knots_v"], dtype=np.float64),
            degree[0],
            degree[1],
            unit,
        )
    except (ValidationError, ValueError, TypeError) as exc:
        raise FormatError(f"invalid NURBS surface: {exc}", path=path) from None


def surface_to_json(surface: NurbsSurface) -> str:
    """JSON text of the surface; floats are written with ``repr`` so the round trip is exact."""
    return json.dumps(surface_to_dict(surface), indent=1, allow_nan=False) + "\n"


def surface_from_json(text: str, *, path: str | os.PathLike[str] | None = None) -> NurbsSurface:
    """Parse :func:`surface_to_json` text (FormatError naming ``path`` on bad input)."""
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as exc:
        raise FormatError(
            f"NURBS surface is not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})",
            path=path,
        ) from None
    return surface_from_dict(obj, path=path)


def write_surface_json(surface: NurbsSurface, path: str | os.PathLike[str]) -> Path:
    """Write the surface as JSON to ``path`` atomically; return the path."""
    target = Path(path)
    write_text_atomic(target, surface_to_json(surface))
    return target


def read_surface_json(path: str | os.PathLike[str]) -> NurbsSurface:
    """Read a surface written by :func:`write_surface_json`.

    Raises:
        FormatError: missing or unreadable file, invalid JSON or an invalid surface.
    """
    source = Path(path)
    try:
        text = source.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise FormatError("no such NURBS surface file", path=source) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise FormatError(f"cannot read NURBS surface file: {exc}", path=source) from None
    return surface_from_json(text, path=source)
