"""Numba kernels that raycast the sparse TSDF volume (:mod:`meshwright.rgbd.raycast`).

Two steps, as InfiniTAM does it: every allocated block is projected into a coarse tile image
that keeps the nearest and farthest depth of the blocks a tile sees (the search range of its
rays), then each pixel's ray marches from the near end: across blocks that do not exist in one
jump to the block's exit, in steps of ``max(tsdf * trunc, voxel)`` through observed voxels
(nearest-voxel reads), and at the first change from + to - the crossing is refined by the secant
of trilinear values; the normal is the normalised gradient of the trilinear interpolant.
Written by hand: no library raycasts this volume layout.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from meshwright.rgbd._tsdf_kernels import UNSEEN_TEST, sample, voxel_slot

TILE = 4


@njit(cache=True, fastmath=True)
def depth_ranges(
    coords: np.ndarray,
    minval: np.ndarray,
    n_blocks: int,
    R: np.ndarray,
    t: np.ndarray,
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    w: int,
    h: int,
    block_size: float,
    min_depth: float,
    max_depth: float,
) -> tuple[np.ndarray, np.ndarray]:
    """(th, tw) nearest / farthest depth of the surface blocks (``minval <= 0``: a negative
    voxel was written there) each ``TILE`` x ``TILE`` tile sees."""
    tw = (w + TILE - 1) // TILE
    th = (h + TILE - 1) // TILE
    zmin = np.full((th, tw), 1e30)
    zmax = np.zeros((th, tw))
    for b in range(n_blocks):
        if minval[b] > 0.0:
            continue
        lo_z = 1e30
        hi_z = -1e30
        lo_u = 1e30
        hi_u = -1e30
        lo_v = 1e30
        hi_v = -1e30
        near = False
        for c in range(8):
            X = (coords[b, 0] + (c & 1)) * block_size
            Y = (coords[b, 1] + ((c >> 1) & 1)) * block_size
            Z = (coords[b, 2] + (c >> 2)) * block_size
            x = R[0, 0] * X + R[0, 1] * Y + R[0, 2] * Z + t[0]
            y = R[1, 0] * X + R[1, 1] * Y + R[1, 2] * Z + t[1]
            z = R[2, 0] * X + R[2, 1] * Y + R[2, 2] * Z + t[2]
            lo_z = min(lo_z, z)
            hi_z = max(hi_z, z)
            if z < 1e-3:
                near = True
                continue
            u = fx * x / z + cx
            v = fy * y / z + cy
            lo_u = min(lo_u, u)
            hi_u = max(hi_u, u)
            lo_v = min(lo_v, v)
            hi_v = max(hi_v, v)
        if hi_z < min_depth or lo_z > max_depth:
            continue
        if near:
            u0, u1, v0, v1 = 0, tw - 1, 0, th - 1
            lo_z = min_depth
        else:
            if hi_u < -0.5 or lo_u > w - 0.5 or hi_v < -0.5 or lo_v > h - 0.5:
                continue
            u0 = max(0, int(np.floor((lo_u + 0.5) / TILE)))
            u1 = min(tw - 1, int(np.floor((hi_u + 0.5) / TILE)))
            v0 = max(0, int(np.floor((lo_v + 0.5) / TILE)))
            v1 = min(th - 1, int(np.floor((hi_v + 0.5) / TILE)))
        for i in range(v0, v1 + 1):
            for j in range(u0, u1 + 1):
                if lo_z < zmin[i, j]:
                    zmin[i, j] = lo_z
                if hi_z > zmax[i, j]:
                    zmax[i, j] = hi_z
    return zmin, zmax


@njit(cache=True, fastmath=True, parallel=True)
def raycast_kernel(
    grid: np.ndarray,
    origin: np.ndarray,
    S: int,
    tsdf: np.ndarray,
    weight: np.ndarray,
    color: np.ndarray,
    minval: np.ndarray,
    use_color: bool,
    Rcw: np.ndarray,
    C: np.ndarray,
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    w: int,
    h: int,
    voxel: float,
    trunc: float,
    zmin: np.ndarray,
    zmax: np.ndarray,
    min_depth: float,
    max_depth: float,
    depth: np.ndarray,
    vertex: np.ndarray,
    normal: np.ndarray,
    rgb: np.ndarray,
    valid: np.ndarray,
) -> None:
    """March one ray per pixel; fills ``depth``, ``vertex``, ``normal`` (camera frame),
    ``rgb`` and ``valid`` where the ray crosses the zero level from + to -.

    The ray is parametrised by its depth ``z`` (metres along the optical axis); missing
    blocks and blocks without a negative voxel (``minval > 0``) are crossed in one jump.
    """
    inv_voxel = 1.0 / voxel
    B = 1 << S
    for v in prange(h):
        grad = np.empty(3)
        col = np.zeros(3)
        ps = np.empty(8, dtype=np.int64)
        ks = np.empty(8, dtype=np.int64)
        y = (v - cy) / fy
        for u in range(w):
            ti = v // TILE
            tj = u // TILE
            if zmin[ti, tj] > 1e29:
                continue
            x = (u - cx) / fx
            norm = np.sqrt(x * x + y * y + 1.0)
            z = max(min_depth, zmin[ti, tj] - 1.5 * voxel)
            z_end = min(max_depth, zmax[ti, tj] + voxel)
            # ray in voxel units: g(z) = o + z * d
            d0 = (Rcw[0, 0] * x + Rcw[0, 1] * y + Rcw[0, 2]) * inv_voxel
            d1 = (Rcw[1, 0] * x + Rcw[1, 1] * y + Rcw[1, 2]) * inv_voxel
            d2 = (Rcw[2, 0] * x + Rcw[2, 1] * y + Rcw[2, 2]) * inv_voxel
            o0 = C[0] * inv_voxel
            o1 = C[1] * inv_voxel
            o2 = C[2] * inv_voxel
            have_prev = False
            prev_val = 0.0
            prev_z = 0.0
            hit = False
            while z <= z_end:
                g0 = o0 + z * d0
                g1 = o1 + z * d1
                g2 = o2 + z * d2
                n0 = int(np.floor(g0 + 0.5))
                n1 = int(np.floor(g1 + 0.5))
                n2 = int(np.floor(g2 + 0.5))
                p, k = voxel_slot(grid, origin, S, n0, n1, n2)
                if p < 0 or minval[p] > 0.0:
                    # jump to where the ray leaves this block (missing, or no surface inside)
                    step = 1e30
                    for a in range(3):
                        ga = g0 if a == 0 else (g1 if a == 1 else g2)
                        da = d0 if a == 0 else (d1 if a == 1 else d2)
                        na = n0 if a == 0 else (n1 if a == 1 else n2)
                        lo = ((na >> S) << S) - 0.5
                        if da > 1e-12:
                            step = min(step, (lo + B - ga) / da)
                        elif da < -1e-12:
                            step = min(step, (lo - ga) / da)
                    z_exit = z + max(step, 0.0)
                    if p >= 0:
                        # free block: the surface may start in the cell across its face
                        have_prev = True
                        prev_val = minval[p]
                        prev_z = max(z, z_exit - voxel / norm)
                    else:
                        have_prev = False
                    z = z_exit + 0.01 * voxel
                    continue
                val = tsdf[p, k]
                if val > UNSEEN_TEST:
                    z += 0.5 * trunc / norm
                    have_prev = False
                    continue
                if val < 0.0:
                    if have_prev:
                        hit = True
                        z = prev_z + (z - prev_z) * prev_val / (prev_val - val)
                    break  # a crossing, or entered from unobserved space / from behind
                have_prev = True
                prev_val = val
                prev_z = z
                z += max(val * trunc, voxel) / norm
            if not hit:
                continue
            # a Newton step on the trilinear tsdf along the ray, then normal and colour there
            ok, f = sample(
                grid, origin, S, tsdf, weight, color, False,
                o0 + z * d0, o1 + z * d1, o2 + z * d2, ps, ks, grad, col,
            )  # fmt: skip
            slope = grad[0] * d0 + grad[1] * d1 + grad[2] * d2
            if not ok or slope >= 0.0:
                continue
            lim = voxel / norm
            z += min(lim, max(-lim, -f / slope))
            ok, f = sample(
                grid, origin, S, tsdf, weight, color, use_color,
                o0 + z * d0, o1 + z * d1, o2 + z * d2, ps, ks, grad, col,
            )  # fmt: skip
            gn = np.sqrt(grad[0] ** 2 + grad[1] ** 2 + grad[2] ** 2)
            if not ok or gn <= 0.0 or z < min_depth or z > max_depth:
                continue
            # world normal -> camera frame (R_wc = Rcw^T)
            depth[v, u] = z
            vertex[v, u, 0] = x * z
            vertex[v, u, 1] = y * z
            vertex[v, u, 2] = z
            for a in range(3):
                normal[v, u, a] = (
                    Rcw[0, a] * grad[0] + Rcw[1, a] * grad[1] + Rcw[2, a] * grad[2]
                ) / gn
            valid[v, u] = True
            if use_color:
                for ch in range(3):
                    rgb[v, u, ch] = np.uint8(min(255.0, max(0.0, col[ch] + 0.5)))
