"""The parameter layout, residuals and sparse Jacobian of a bundle adjustment problem.

Unknown vector, in this order (the camera-side block first, as the Schur complement of
:mod:`.bundle_covariance` expects)::

    per camera: rotation increment w (3, rad), centre C (3, world unit)
                (first camera held by the gauge; second camera: 2 direction parameters
                 on the sphere of its baseline to the first)
    intrinsics: per block (shared: 1; per_camera: one per camera) the refined names
    points:     x, y, z of each point that is an unknown (world unit)

Residual vector: ``(u, v)`` projected minus observed pixels of each observation times its
weight ``sigma_px / sigma_i``, then ``(X - X_ctrl) sigma_px / sigma_ctrl`` of each weighted
control point. A :class:`Problem` holds the layout and the current reference state (rotations
``R0``, centres, intrinsic table, points); :meth:`Problem.rebased` moves the reference to a
solution so that rotation increments restart at zero.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from meshwright.core.camera import Camera
from meshwright.geometry.bundle_jacobian import (
    INTRINSIC_NAMES,
    left_jacobian,
    project,
    project_with_derivatives,
    rotvec_to_matrix,
)

# Column of each refinable name in the per-camera table (fx, fy, s, cx, cy, k1, k2, p1, p2, k3).
_TABLE_COLUMN = {"f": 0, "cx": 3, "cy": 4, "k1": 5, "k2": 6, "p1": 7, "p2": 8, "k3": 9}


def camera_table(cameras: Sequence[Camera], *, shared: bool) -> np.ndarray:
    """(n_cameras, 10) float64 fx, fy, s, cx, cy, k1, k2, p1, p2, k3 (the first camera's row
    for every camera when ``shared``)."""
    rows = np.array(
        [[c.K[0, 0], c.K[1, 1], c.K[0, 1], c.K[0, 2], c.K[1, 2], *c.dist] for c in cameras]
    )
    if shared:
        rows[:] = rows[0]
    return rows


def _perpendicular_basis(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    helper = np.eye(3)[int(np.argmin(np.abs(u)))]
    e1 = np.cross(u, helper)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(u, e1)


@dataclass(frozen=True, eq=False)
class Problem:
    """Layout and reference state of one bundle adjustment (see the module docstring)."""

    R0: np.ndarray  # (nc, 3, 3)
    C0: np.ndarray  # (nc, 3)
    table: np.ndarray  # (nc, 10)
    X0: np.ndarray  # (n, 3)
    cam_of_obs: np.ndarray  # (m,)
    pt_of_obs: np.ndarray  # (m,)
    uv: np.ndarray  # (m, 2)
    weights: np.ndarray  # (m,)
    control_pts: np.ndarray  # (k,)
    control_xyz: np.ndarray  # (k, 3)
    control_weight: np.ndarray  # (k, 3)
    rot_col: np.ndarray  # (nc, 3) -1 held
    cen_col: np.ndarray  # (nc, 3) -1 held or on the sphere
    sphere_cam: int  # -1 if none
    sphere_col: np.ndarray  # (2,)
    cam_block: np.ndarray  # (nc,) -1 if intrinsics held
    intr_col: np.ndarray  # (n_blocks, 8) -1 not refined
    pt_col: np.ndarray  # (n, 3) -1 held
    n_camera_params: int
    n_params: int
    labels: tuple[str, ...]
    rows: np.ndarray
    cols: np.ndarray

    # -- sizes --------------------------------------------------------------------------------
    @property
    def n_rows(self) -> int:
        return 2 * len(self.uv) + 3 * len(self.control_pts)

    @property
    def free_points(self) -> np.ndarray:
        """(n,) bool points that are unknowns."""
        return np.asarray(self.pt_col[:, 0] >= 0)

    def describe(self) -> str:
        nc = len(self.R0)
        n_pose = int(
            (self.rot_col >= 0).sum() + (self.cen_col >= 0).sum() + 2 * (self.sphere_cam >= 0)
        )
        n_intr = int((self.intr_col >= 0).sum())
        n_pts = int((self.pt_col >= 0).sum())
        return (
            f"{n_pose} pose parameters of {nc} cameras, {n_intr} intrinsics, "
            f"{n_pts} point coordinates"
        )

    # -- state --------------------------------------------------------------------------------
    def _sphere(self) -> tuple[np.ndarray, float, np.ndarray, np.ndarray]:
        base = self.C0[self.sphere_cam] - self.C0[0]
        d = float(np.linalg.norm(base))
        u0 = base / d
        e1, e2 = _perpendicular_basis(u0)
        return u0, d, e1, e2

    def x0(self) -> np.ndarray:
        """The unknown vector at the reference state."""
        x = np.zeros(self.n_params)
        free = self.cen_col[:, 0] >= 0
        x[self.cen_col[free]] = self.C0[free]
        for b in range(len(self.intr_col)):
            cam = int(np.flatnonzero(self.cam_block == b)[0])
            for k, name in enumerate(INTRINSIC_NAMES):
                if self.intr_col[b, k] >= 0:
                    x[self.intr_col[b, k]] = self.table[cam, _TABLE_COLUMN[name]]
        pts = self.pt_col[:, 0] >= 0
        x[self.pt_col[pts]] = self.X0[pts]
        return x

    def unpack(
        self, x: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Rotation increments (nc, 3), centres (nc, 3), table (nc, 10), points (n, 3) and the
        (3, 2) derivative of the sphere camera's centre w.r.t. its 2 parameters."""
        nc = len(self.R0)
        w = np.zeros((nc, 3))
        rf = self.rot_col[:, 0] >= 0
        w[rf] = x[self.rot_col[rf]]
        C = self.C0.copy()
        cf = self.cen_col[:, 0] >= 0
        C[cf] = x[self.cen_col[cf]]
        G = np.zeros((3, 2))
        if self.sphere_cam >= 0:
            u0, d, e1, e2 = self._sphere()
            a, b = x[self.sphere_col]
            v = u0 + a * e1 + b * e2
            nv = float(np.linalg.norm(v))
            u = v / nv
            C[self.sphere_cam] = self.C0[0] + d * u
            G = d * (np.eye(3) - np.outer(u, u)) / nv @ np.column_stack([e1, e2])
        table = self.table.copy()
        for c in range(nc):
            b = self.cam_block[c]
            if b < 0:
                continue
            for k, name in enumerate(INTRINSIC_NAMES):
                col = self.intr_col[b, k]
                if col < 0:
                    continue
                if name == "f":
                    table[c, 1] = x[col] * self.table[c, 1] / self.table[c, 0]
                table[c, _TABLE_COLUMN[name]] = x[col]
        X = self.X0.copy()
        pf = self.pt_col[:, 0] >= 0
        X[pf] = x[self.pt_col[pf]]
        return w, C, table, X, G

    # -- evaluation ---------------------------------------------------------------------------
    def residuals(self, x: np.ndarray) -> np.ndarray:
        """(n_rows,) float64 weighted residuals, px."""
        w, C, table, X, _ = self.unpack(x)
        R = rotvec_to_matrix(w) @ self.R0
        c, j = self.cam_of_obs, self.pt_of_obs
        uv = project(X[j], R[c], C[c], table[c])
        r_obs = (uv - self.uv) * self.weights[:, None]
        r_ctrl = (X[self.control_pts] - self.control_xyz) * self.control_weight
        return np.concatenate([r_obs.ravel(), r_ctrl.ravel()])

    def jacobian(self, x: np.ndarray) -> sp.csr_matrix:
        """(n_rows, n_params) sparse Jacobian of :meth:`residuals` (analytic)."""
        w, C, table, X, G = self.unpack(x)
        R = rotvec_to_matrix(w) @ self.R0
        Jl = left_jacobian(w)
        c, j = self.cam_of_obs, self.pt_of_obs
        pd = project_with_derivatives(X[j], R[c], C[c], Jl[c], table[c])
        wt = self.weights[:, None, None]
        vals = []
        sel = self.rot_col[c, 0] >= 0
        vals.append((pd.d_rotation[sel] * wt[sel]).ravel())
        sel = self.cen_col[c, 0] >= 0
        vals.append((pd.d_centre[sel] * wt[sel]).ravel())
        sel = c == self.sphere_cam
        vals.append(((pd.d_centre[sel] @ G) * wt[sel]).ravel())
        if len(self.intr_col):
            refined = self.intr_col[0] >= 0  # the same names in every block
            sel = self.cam_block[c] >= 0
            vals.append((pd.d_intrinsics[sel][:, :, refined] * wt[sel]).ravel())
        sel = self.pt_col[j, 0] >= 0
        vals.append((pd.d_point[sel] * wt[sel]).ravel())
        vals.append(self.control_weight.ravel())
        data = np.concatenate(vals)
        return sp.csr_matrix((data, (self.rows, self.cols)), shape=(self.n_rows, self.n_params))

    def sparsity(self) -> sp.csr_matrix:
        """(n_rows, n_params) 0/1 sparsity pattern of the Jacobian."""
        ones = np.ones(len(self.rows))
        return sp.csr_matrix((ones, (self.rows, self.cols)), shape=(self.n_rows, self.n_params))

    # -- results ------------------------------------------------------------------------------
    def rebased(self, x: np.ndarray) -> tuple[Problem, np.ndarray]:
        """The same problem with its reference state at ``x``, and its unknown vector there."""
        w, C, table, X, _ = self.unpack(x)
        new = dataclasses.replace(self, R0=rotvec_to_matrix(w) @ self.R0, C0=C, table=table, X0=X)
        return new, new.x0()

    def cameras(self, cameras: Sequence[Camera]) -> tuple[Camera, ...]:
        """The given cameras with the reference state's poses and intrinsics."""
        out = []
        for i, cam in enumerate(cameras):
            fx, fy, s, cx, cy, *dist = self.table[i]
            K = np.array([[fx, s, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
            R = self.R0[i]
            out.append(cam.replace(K=K, dist=np.array(dist), R=R, t=-R @ self.C0[i]))
        return tuple(out)

    def pose_covariance(self, cov: np.ndarray) -> np.ndarray:
        """(nc, 6, 6) covariance of (w, C) per camera from the camera-side covariance."""
        nc = len(self.R0)
        out = np.zeros((nc, 6, 6))
        for i in range(nc):
            T = np.zeros((6, self.n_camera_params))
            for a in range(3):
                if self.rot_col[i, a] >= 0:
                    T[a, self.rot_col[i, a]] = 1.0
                if self.cen_col[i, a] >= 0:
                    T[3 + a, self.cen_col[i, a]] = 1.0
            if i == self.sphere_cam:
                _, d, e1, e2 = self._sphere()
                T[3:, self.sphere_col] = d * np.column_stack([e1, e2])
            out[i] = T @ cov @ T.T
        return out

    def intrinsics_covariance(self, cov: np.ndarray) -> np.ndarray:
        """(n_blocks, k, k) covariance of the refined intrinsics of each block."""
        blocks = [cov[np.ix_(cols[cols >= 0], cols[cols >= 0])] for cols in self.intr_col]
        k = int((self.intr_col[0] >= 0).sum()) if len(self.intr_col) else 0
        return np.array(blocks).reshape(len(blocks), k, k)


def build_problem(
    *,
    R0: np.ndarray,
    C0: np.ndarray,
    table: np.ndarray,
    X0: np.ndarray,
    cam_of_obs: np.ndarray,
    pt_of_obs: np.ndarray,
    uv: np.ndarray,
    weights: np.ndarray,
    intrinsics: str,
    refine: tuple[str, ...],
    estimated: np.ndarray,
    control_pts: np.ndarray,
    control_xyz: np.ndarray,
    control_weight: np.ndarray | None,
    gauge: bool,
    names: tuple[str, ...],
) -> Problem:
    """Lay out the unknowns and the Jacobian pattern of a bundle adjustment.

    Args:
        R0, C0, table, X0: reference rotations (nc, 3, 3), centres (nc, 3), intrinsic table
            (nc, 10) and points (n, 3).
        cam_of_obs, pt_of_obs, uv, weights: the m observations used.
        intrinsics, refine: the intrinsics mode and the refined names.
        estimated: (n,) bool points that are unknowns.
        control_pts, control_xyz, control_weight: weighted control pseudo-observations
            (point index, coordinates, ``sigma_px / sigma``) or empty.
        gauge: hold the first camera and the baseline to the second (no control).
        names: camera names, for the parameter labels.
    """
    nc, n = len(R0), len(X0)
    labels: list[str] = []
    rot_col = -np.ones((nc, 3), np.int64)
    cen_col = -np.ones((nc, 3), np.int64)
    sphere_cam = 1 if gauge else -1
    sphere_col = -np.ones(2, np.int64)
    col = 0
    for i in range(nc):
        if gauge and i == 0:
            continue
        rot_col[i] = np.arange(col, col + 3)
        labels += [f"{names[i]}.{a}" for a in ("rx", "ry", "rz")]
        col += 3
        if i == sphere_cam:
            sphere_col[:] = np.arange(col, col + 2)
            labels += [f"{names[i]}.baseline_a", f"{names[i]}.baseline_b"]
            col += 2
        else:
            cen_col[i] = np.arange(col, col + 3)
            labels += [f"{names[i]}.{a}" for a in ("X0", "Y0", "Z0")]
            col += 3
    if intrinsics == "fixed" or not refine:
        cam_block = -np.ones(nc, np.int64)
        n_blocks = 0
    elif intrinsics == "shared":
        cam_block, n_blocks = np.zeros(nc, np.int64), 1
    else:
        cam_block, n_blocks = np.arange(nc, dtype=np.int64), nc
    intr_col = -np.ones((n_blocks, len(INTRINSIC_NAMES)), np.int64)
    for b in range(n_blocks):
        block_name = "shared" if intrinsics == "shared" else names[b]
        for k, name in enumerate(INTRINSIC_NAMES):
            if name in refine:
                intr_col[b, k] = col
                labels.append(f"{block_name}.{name}")
                col += 1
    n_camera_params = col
    pt_col = -np.ones((n, 3), np.int64)
    free = np.flatnonzero(estimated)
    pt_col[free] = n_camera_params + 3 * np.arange(len(free))[:, None] + np.arange(3)
    n_params = n_camera_params + 3 * len(free)

    c, j = cam_of_obs, pt_of_obs
    base_rows = 2 * np.arange(len(c))
    rows, cols = [], []

    def add(sel: np.ndarray, colidx: np.ndarray) -> None:
        # colidx: (m_sel, k) columns; rows 2k, 2k + 1 each against all k columns
        k = colidx.shape[1]
        r = base_rows[sel][:, None, None] + np.arange(2)[None, :, None]
        rows.append(np.broadcast_to(r, (len(r), 2, k)).ravel())
        cols.append(np.broadcast_to(colidx[:, None, :], (len(r), 2, k)).ravel())

    sel = rot_col[c, 0] >= 0
    add(sel, rot_col[c[sel]])
    sel = cen_col[c, 0] >= 0
    add(sel, cen_col[c[sel]])
    sel = c == sphere_cam
    add(sel, np.broadcast_to(sphere_col, (int(sel.sum()), 2)))
    if n_blocks:
        sel = cam_block[c] >= 0
        refined_cols = intr_col[:, intr_col[0] >= 0]
        add(sel, refined_cols[cam_block[c[sel]]])
    sel = pt_col[j, 0] >= 0
    add(sel, pt_col[j[sel]])
    k = len(control_pts)
    rows.append(2 * len(c) + np.arange(3 * k))
    cols.append(pt_col[control_pts].ravel())
    cw = np.ones((0, 3)) if control_weight is None else np.asarray(control_weight)
    return Problem(
        R0=np.asarray(R0),
        C0=np.asarray(C0),
        table=np.asarray(table),
        X0=np.asarray(X0),
        cam_of_obs=c,
        pt_of_obs=j,
        uv=np.asarray(uv),
        weights=np.asarray(weights),
        control_pts=np.asarray(control_pts, np.int64),
        control_xyz=np.asarray(control_xyz)[: len(control_pts)] if k else np.zeros((0, 3)),
        control_weight=cw if k else np.zeros((0, 3)),
        rot_col=rot_col,
        cen_col=cen_col,
        sphere_cam=sphere_cam,
        sphere_col=sphere_col,
        cam_block=cam_block,
        intr_col=intr_col,
        pt_col=pt_col,
        n_camera_params=n_camera_params,
        n_params=n_params,
        labels=tuple(labels),
        rows=np.concatenate(rows).astype(np.int64),
        cols=np.concatenate(cols).astype(np.int64),
    )
