"""numba kernels of :mod:`meshwright.rgbd.odometry`: vertex/normal maps, pyramids, and the
parallel reduction of the 6x6 Gauss-Newton normal equations of the hybrid (point-to-plane +
photometric) RGB-D odometry.

Written by hand because no library exposes these steps on numpy arrays: Open3D's odometry is
a closed box (its own pyramid, association and solver), and OpenCV's ``rgbd`` module is not in
the pip wheels.

The reduction is split by image rows (``prange``): each row accumulates its own sums into one
row of the output and the caller adds them up, so no two threads write the same memory.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numba import njit

#: layout of one row of :func:`reduce_hybrid`'s output
N_H = 21  # upper triangle of the 6x6 combined (weighted) normal matrix
OFF_B = N_H  # 6 entries of the right-hand side
OFF_HG = OFF_B + 6  # upper triangle of the geometric information matrix (unit weights)
OFF_STATS = OFF_HG + N_H
# stats: valid source pixels, geometric inliers, sum r_g^2, photometric samples, sum r_i^2,
# robust cost
N_STATS = 6
N_ACC = OFF_STATS + N_STATS

#: fast-math without "no NaNs": the kernels test NaN (missing vertices, normals, intensities)
_FAST = {"nsz", "arcp", "contract", "afn", "reassoc"}


@njit(cache=True, fastmath=_FAST, parallel=True)
def vertex_map(
    depth: np.ndarray, fx: float, fy: float, cx: float, cy: float, zmin: float, zmax: float
) -> np.ndarray:  # pragma: no cover - numba
    """(h, w, 3) float32 camera-frame points of a depth map (NaN where invalid)."""
    h, w = depth.shape
    out = np.empty((h, w, 3), dtype=np.float32)
    for v in numba.prange(h):
        for u in range(w):
            z = depth[v, u]
            if z > zmin and z < zmax:
                out[v, u, 0] = (u - cx) / fx * z
                out[v, u, 1] = (v - cy) / fy * z
                out[v, u, 2] = z
            else:
                out[v, u, 0] = np.nan
                out[v, u, 1] = np.nan
                out[v, u, 2] = np.nan
    return out


@njit(cache=True, fastmath=False, parallel=True)
def normal_map(vertex: np.ndarray, max_jump: float) -> np.ndarray:  # pragma: no cover - numba
    """(h, w, 3) float32 unit normals from the cross product of the neighbour differences.

    Central differences (right - left) x (down - up); a one-sided difference where one
    neighbour is missing; NaN where a neighbour step exceeds ``max_jump`` times the depth
    (a depth discontinuity) or no difference exists. Normals face the camera.
    """
    h, w, _ = vertex.shape
    out = np.full((h, w, 3), np.nan, dtype=np.float32)
    for v in numba.prange(h):
        for u in range(w):
            z = vertex[v, u, 2]
            if not (z > 0):
                continue
            lim = max_jump * z
            # horizontal difference
            ok_r = u + 1 < w and abs(vertex[v, u + 1, 2] - z) < lim
            ok_l = u > 0 and abs(vertex[v, u - 1, 2] - z) < lim
            if ok_r and ok_l:
                a0 = vertex[v, u + 1, 0] - vertex[v, u - 1, 0]
                a1 = vertex[v, u + 1, 1] - vertex[v, u - 1, 1]
                a2 = vertex[v, u + 1, 2] - vertex[v, u - 1, 2]
            elif ok_r:
                a0 = vertex[v, u + 1, 0] - vertex[v, u, 0]
                a1 = vertex[v, u + 1, 1] - vertex[v, u, 1]
                a2 = vertex[v, u + 1, 2] - z
            elif ok_l:
                a0 = vertex[v, u, 0] - vertex[v, u - 1, 0]
                a1 = vertex[v, u, 1] - vertex[v, u - 1, 1]
                a2 = z - vertex[v, u - 1, 2]
            else:
                continue
            ok_d = v + 1 < h and abs(vertex[v + 1, u, 2] - z) < lim
            ok_u = v > 0 and abs(vertex[v - 1, u, 2] - z) < lim
            if ok_d and ok_u:
                b0 = vertex[v + 1, u, 0] - vertex[v - 1, u, 0]
                b1 = vertex[v + 1, u, 1] - vertex[v - 1, u, 1]
                b2 = vertex[v + 1, u, 2] - vertex[v - 1, u, 2]
            elif ok_d:
                b0 = vertex[v + 1, u, 0] - vertex[v, u, 0]
                b1 = vertex[v + 1, u, 1] - vertex[v, u, 1]
                b2 = vertex[v + 1, u, 2] - z
            elif ok_u:
                b0 = vertex[v, u, 0] - vertex[v - 1, u, 0]
                b1 = vertex[v, u, 1] - vertex[v - 1, u, 1]
                b2 = z - vertex[v - 1, u, 2]
            else:
                continue
            n0 = a1 * b2 - a2 * b1
            n1 = a2 * b0 - a0 * b2
            n2 = a0 * b1 - a1 * b0
            nn = math.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
            if nn <= 0.0:
                continue
            if n0 * vertex[v, u, 0] + n1 * vertex[v, u, 1] + n2 * z > 0.0:
                nn = -nn
            out[v, u, 0] = n0 / nn
            out[v, u, 1] = n1 / nn
            out[v, u, 2] = n2 / nn
    return out


@njit(cache=True, fastmath=False, parallel=True)
def downsample(
    vertex: np.ndarray, intensity: np.ndarray, max_jump: float
) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover - numba
    """Halve a vertex map and an intensity image by 2 x 2 block averages.

    Vertices: the mean of the block's valid vertices within ``max_jump * z`` of the nearest
    one (no averaging across depth edges). Intensity: the mean of the block's finite values.
    The level's pixel (u, v) then sits at (2u + 0.5, 2v + 0.5) of the finer level.
    """
    h, w, _ = vertex.shape
    h2 = h // 2
    w2 = w // 2
    vo = np.full((h2, w2, 3), np.nan, dtype=np.float32)
    io = np.full((h2, w2), np.nan, dtype=np.float32)
    for v in numba.prange(h2):
        for u in range(w2):
            zref = np.inf
            isum = 0.0
            icnt = 0
            for dv in range(2):
                for du in range(2):
                    z = vertex[2 * v + dv, 2 * u + du, 2]
                    if z > 0 and z < zref:
                        zref = z
                    val = intensity[2 * v + dv, 2 * u + du]
                    if val == val:
                        isum += val
                        icnt += 1
            if icnt > 0:
                io[v, u] = isum / icnt
            if zref == np.inf:
                continue
            s0 = 0.0
            s1 = 0.0
            s2 = 0.0
            cnt = 0
            for dv in range(2):
                for du in range(2):
                    z = vertex[2 * v + dv, 2 * u + du, 2]
                    if z > 0 and z - zref < max_jump * zref:
                        s0 += vertex[2 * v + dv, 2 * u + du, 0]
                        s1 += vertex[2 * v + dv, 2 * u + du, 1]
                        s2 += z
                        cnt += 1
            vo[v, u, 0] = s0 / cnt
            vo[v, u, 1] = s1 / cnt
            vo[v, u, 2] = s2 / cnt
    return vo, io


@njit(cache=True, fastmath=_FAST, inline="always")
def _bilinear(img: np.ndarray, x: float, y: float) -> float:  # pragma: no cover - numba
    x0 = math.floor(x)
    y0 = math.floor(y)
    ax = x - x0
    ay = y - y0
    return (1.0 - ay) * ((1.0 - ax) * img[y0, x0] + ax * img[y0, x0 + 1]) + ay * (
        (1.0 - ax) * img[y0 + 1, x0] + ax * img[y0 + 1, x0 + 1]
    )


@njit(cache=True, fastmath=_FAST, inline="always")
def _accumulate(acc: np.ndarray, off: int, J: np.ndarray, wgt: float) -> None:  # pragma: no cover
    k = off
    for a in range(6):
        ja = J[a] * wgt
        for b in range(a, 6):
            acc[k] += ja * J[b]
            k += 1


@njit(cache=True, fastmath=_FAST, parallel=True)
def reduce_hybrid(
    src_v: np.ndarray,
    src_n: np.ndarray,
    src_i: np.ndarray,
    T: np.ndarray,
    tgt_v: np.ndarray,
    tgt_n: np.ndarray,
    tgt_i: np.ndarray,
    tgt_gx: np.ndarray,
    tgt_gy: np.ndarray,
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    dist_thr: float,
    cos_thr: float,
    huber_g: float,
    huber_i: float,
    w_geo: float,
    w_photo: float,
    depth_weight: bool,
    stride: int,
    want_info: bool,
) -> np.ndarray:  # pragma: no cover - numba
    """Per-row sums of the hybrid Gauss-Newton normal equations at the pose ``T``.

    Source vertices ``p`` (stride ``stride``) go to ``q = T p`` in the target camera and are
    associated projectively with the nearest target pixel. A pair counts when both have a
    vertex and a normal, ``|q - v_t| < dist_thr`` and the normals agree (``cos > cos_thr``).
    Residuals: point-to-plane ``r_g = n_t . (q - v_t)`` and photometric
    ``r_i = I_t(pi(q)) - I_s(p)`` (bilinear); Jacobians for a left se(3) increment
    ``(omega, v)``: ``[q x n_t, n_t]`` and ``[q x g, g]`` with ``g = grad I_t . d pi / d q``.
    Each residual has a Huber weight; ``w_geo``/``w_photo`` scale the two terms (1/sigma^2).
    With ``depth_weight`` the geometric weight falls as ``1 / z^2`` (Kinect noise grows as
    ``z^2``; 1 at 1 m). ``want_info`` also sums the unweighted geometric information.
    Returns ``(rows, N_ACC)``: see the ``OFF_*`` constants.
    """
    h, w, _ = src_v.shape
    ht, wt, _ = tgt_v.shape
    rows = (h + stride - 1) // stride
    out = np.zeros((rows, N_ACC), dtype=np.float64)
    r00, r01, r02, t0 = T[0, 0], T[0, 1], T[0, 2], T[0, 3]
    r10, r11, r12, t1 = T[1, 0], T[1, 1], T[1, 2], T[1, 3]
    r20, r21, r22, t2 = T[2, 0], T[2, 1], T[2, 2], T[2, 3]
    use_photo = w_photo > 0.0
    for row in numba.prange(rows):
        v = row * stride
        acc = np.zeros(N_ACC, dtype=np.float64)
        J = np.empty(6, dtype=np.float64)
        for u in range(0, w, stride):
            px = src_v[v, u, 0]
            if px != px:
                continue
            acc[OFF_STATS] += 1.0
            py = src_v[v, u, 1]
            pz = src_v[v, u, 2]
            qx = r00 * px + r01 * py + r02 * pz + t0
            qy = r10 * px + r11 * py + r12 * pz + t1
            qz = r20 * px + r21 * py + r22 * pz + t2
            if qz <= 1e-6:
                continue
            uf = fx * qx / qz + cx
            vf = fy * qy / qz + cy
            if not (uf > -0.5 and vf > -0.5 and uf < wt - 0.5 and vf < ht - 0.5):
                continue
            ui = int(uf + 0.5)
            vi = int(vf + 0.5)
            tvx = tgt_v[vi, ui, 0]
            tnx = tgt_n[vi, ui, 0]
            if tvx != tvx or tnx != tnx:
                continue
            dx = qx - tvx
            dy = qy - tgt_v[vi, ui, 1]
            dz = qz - tgt_v[vi, ui, 2]
            if dx * dx + dy * dy + dz * dz > dist_thr * dist_thr:
                continue
            snx = src_n[v, u, 0]
            if snx != snx:
                continue
            sny = src_n[v, u, 1]
            snz = src_n[v, u, 2]
            nx = tnx
            ny = tgt_n[vi, ui, 1]
            nz = tgt_n[vi, ui, 2]
            c = (
                nx * (r00 * snx + r01 * sny + r02 * snz)
                + ny * (r10 * snx + r11 * sny + r12 * snz)
                + nz * (r20 * snx + r21 * sny + r22 * snz)
            )
            if c < cos_thr:
                continue
            r = nx * dx + ny * dy + nz * dz
            ar = abs(r)
            wr = 1.0 if ar <= huber_g else huber_g / ar
            if depth_weight:
                wr /= qz * qz
            acc[OFF_STATS + 1] += 1.0
            acc[OFF_STATS + 2] += r * r
            J[0] = qy * nz - qz * ny
            J[1] = qz * nx - qx * nz
            J[2] = qx * ny - qy * nx
            J[3] = nx
            J[4] = ny
            J[5] = nz
            if want_info:
                _accumulate(acc, OFF_HG, J, 1.0)
            wg = w_geo * wr
            _accumulate(acc, 0, J, wg)
            for a in range(6):
                acc[OFF_B + a] += wg * J[a] * r
            if ar <= huber_g:
                acc[OFF_STATS + 5] += w_geo * 0.5 * r * r
            else:
                acc[OFF_STATS + 5] += w_geo * huber_g * (ar - 0.5 * huber_g)
            if not use_photo:
                continue
            if not (uf >= 0.0 and vf >= 0.0 and uf < wt - 1.0 and vf < ht - 1.0):
                continue
            it = _bilinear(tgt_i, uf, vf)
            gx = _bilinear(tgt_gx, uf, vf)
            gy = _bilinear(tgt_gy, uf, vf)
            si = src_i[v, u]
            if not (it == it and gx == gx and gy == gy and si == si):
                continue
            ri = it - si
            ari = abs(ri)
            wi = 1.0 if ari <= huber_i else huber_i / ari
            iz = 1.0 / qz
            g0 = gx * fx * iz
            g1 = gy * fy * iz
            g2 = -(g0 * qx + g1 * qy) * iz
            J[0] = qy * g2 - qz * g1
            J[1] = qz * g0 - qx * g2
            J[2] = qx * g1 - qy * g0
            J[3] = g0
            J[4] = g1
            J[5] = g2
            wp = w_photo * wi
            _accumulate(acc, 0, J, wp)
            for a in range(6):
                acc[OFF_B + a] += wp * J[a] * ri
            acc[OFF_STATS + 3] += 1.0
            acc[OFF_STATS + 4] += ri * ri
            if ari <= huber_i:
                acc[OFF_STATS + 5] += w_photo * 0.5 * ri * ri
            else:
                acc[OFF_STATS + 5] += w_photo * huber_i * (ari - 0.5 * huber_i)
        out[row, :] = acc
    return out


def unpack_symmetric(upper: np.ndarray) -> np.ndarray:
    """(6, 6) symmetric matrix from its 21 upper-triangle entries (row-major)."""
    m = np.zeros((6, 6), dtype=np.float64)
    iu = np.triu_indices(6)
    m[iu] = upper
    m.T[iu] = upper
    return m
