"""Numba kernels of the sparse TSDF volume (:mod:`meshwright.rgbd.tsdf`): block allocation,
integration, voxel lookups and trilinear sampling.

Storage: blocks of ``B^3`` voxels in pools (``tsdf`` ``(cap, B^3) float32``, ``weight``
``(cap, B^3) uint16``, ``color`` ``(cap, B^3, 3) uint16`` in 1/256 of a digital number); a
dense grid of block indices (``int32``, -1 = no block) whose cell ``(i, j, k)`` is the block
at block coordinate ``origin + (i, j, k)``. Voxel
``(x, y, z)`` (global integer indices) sits at the world point ``(x, y, z) * voxel``; inside its
block it is entry ``lx + B * (ly + B * lz)``. A voxel never observed holds tsdf ``UNSEEN``
(weight 0), so that the readers test the tsdf alone. Written by hand: no library offers a sparse,
coloured TSDF on the CPU that is faster than Open3D's (which these kernels replace).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

UNSEEN = 4.0  # tsdf of a voxel never observed (fused values lie in [-1, 1])
MAX_WEIGHT = 65535  # uint16 weights stop counting here (the average then moves 1/65536)
UNSEEN_TEST = 1.5  # tsdf above this: unobserved (readers need not read the weights)


@njit(cache=True, fastmath=True)
def band_segments(
    depth: np.ndarray,
    R: np.ndarray,
    t: np.ndarray,
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    stride: int,
    max_depth: float,
    trunc: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """World end points of the truncation band ``[d - trunc, d + trunc]`` (in depth) along the
    ray of every ``stride``-th valid pixel: ``(n, 3)`` near ends, ``(n, 3)`` far ends and the
    ``(3,)`` lower and upper corners of their bounding box."""
    h, w = depth.shape
    hs = (h + stride - 1) // stride
    ws = (w + stride - 1) // stride
    near = np.empty((hs * ws, 3))
    far = np.empty((hs * ws, 3))
    lo = np.full(3, 1e30)
    hi = np.full(3, -1e30)
    m = 0
    for r in range(hs):
        v = r * stride
        y = (v - cy) / fy
        for c in range(ws):
            u = c * stride
            d = depth[v, u]
            if not (d > 0.0 and d <= max_depth):
                continue
            x = (u - cx) / fx
            z0 = max(d - trunc, 1e-3)
            z1 = d + trunc
            for a in range(3):
                ray = R[a, 0] * x + R[a, 1] * y + R[a, 2]
                p0 = ray * z0 + t[a]
                p1 = ray * z1 + t[a]
                near[m, a] = p0
                far[m, a] = p1
                lo[a] = min(lo[a], min(p0, p1))
                hi[a] = max(hi[a], max(p0, p1))
            m += 1
    return near[:m], far[:m], lo, hi


@njit(cache=True, fastmath=True)
def touched_cells(
    near: np.ndarray,
    far: np.ndarray,
    block_size: float,
    origin: np.ndarray,
    shape: np.ndarray,
    stamp: np.ndarray,
    frame: int,
) -> np.ndarray:
    """Flat grid cells of the blocks the segments ``near -> far`` pass, each listed once.

    Each segment is sampled every half block (and at both ends); ``stamp`` (the grid's shape,
    int32) marks the cells already listed for ``frame``.
    """
    n = near.shape[0]
    out = np.empty(max(64, 2 * n), dtype=np.int64)
    m = 0
    sy = shape[2]
    sx = shape[1] * shape[2]
    flat = stamp.ravel()
    inv = 1.0 / block_size
    for i in range(n):
        dx = far[i, 0] - near[i, 0]
        dy = far[i, 1] - near[i, 1]
        dz = far[i, 2] - near[i, 2]
        length = np.sqrt(dx * dx + dy * dy + dz * dz)
        steps = int(length * inv * 2.0) + 1
        for s in range(steps + 1):
            f = s / steps
            a = int(np.floor((near[i, 0] + f * dx) * inv)) - origin[0]
            b = int(np.floor((near[i, 1] + f * dy) * inv)) - origin[1]
            c = int(np.floor((near[i, 2] + f * dz) * inv)) - origin[2]
            cell = a * sx + b * sy + c
            if flat[cell] != frame:
                flat[cell] = frame
                if m == out.shape[0]:
                    grown = np.empty(2 * m, dtype=np.int64)
                    grown[:m] = out
                    out = grown
                out[m] = cell
                m += 1
    return out[:m]


@njit(cache=True, fastmath=True, parallel=True)
def integrate_blocks(
    active: np.ndarray,
    coords: np.ndarray,
    tsdf: np.ndarray,
    weight: np.ndarray,
    color: np.ndarray,
    minval: np.ndarray,
    depth: np.ndarray,
    image: np.ndarray,
    use_color: bool,
    R: np.ndarray,
    t: np.ndarray,
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    voxel: float,
    B: int,
    trunc: float,
    max_depth: float,
) -> int:
    """Fuse one depth frame into the blocks ``active`` (pool indices); returns voxels updated.

    ``R, t``: world to camera. Per voxel: project its centre to the nearest pixel, ``sdf =
    depth - z`` (along the optical axis), skip ``sdf < -trunc``, fuse ``min(1, sdf / trunc)``
    by a running average with unit weight (colour likewise). ``minval[p]`` keeps the least
    tsdf ever written into block ``p`` (a lower bound of its current values: a block whose
    bound is > 0 holds no surface, and the raycast skips it).
    """
    h, w = depth.shape
    n = active.shape[0]
    counts = np.zeros(n, dtype=np.int64)
    inv_trunc = 1.0 / trunc
    for bi in prange(n):
        p = active[bi]
        bx = coords[p, 0] * B * voxel
        by = coords[p, 1] * B * voxel
        bz = coords[p, 2] * B * voxel
        c0 = R[0, 0] * bx + R[0, 1] * by + R[0, 2] * bz + t[0]
        c1 = R[1, 0] * bx + R[1, 1] * by + R[1, 2] * bz + t[1]
        c2 = R[2, 0] * bx + R[2, 1] * by + R[2, 2] * bz + t[2]
        cnt = 0
        lowest = 2.0
        for lz in range(B):
            for ly in range(B):
                q0 = c0 + (R[0, 1] * ly + R[0, 2] * lz) * voxel
                q1 = c1 + (R[1, 1] * ly + R[1, 2] * lz) * voxel
                q2 = c2 + (R[2, 1] * ly + R[2, 2] * lz) * voxel
                base = B * (ly + B * lz)
                for lx in range(B):
                    z = q2 + R[2, 0] * lx * voxel
                    if z <= 0.0:
                        continue
                    iz = 1.0 / z
                    uf = fx * (q0 + R[0, 0] * lx * voxel) * iz + cx + 0.5
                    vf = fy * (q1 + R[1, 0] * lx * voxel) * iz + cy + 0.5
                    if uf < 0.0 or vf < 0.0 or uf >= w or vf >= h:
                        continue
                    u = int(uf)
                    v = int(vf)
                    d = depth[v, u]
                    if d <= 0.0 or d > max_depth:
                        continue
                    sdf = d - z
                    if sdf < -trunc:
                        continue
                    val = sdf * inv_trunc
                    if val > 1.0:
                        val = 1.0
                    k = base + lx
                    wi = weight[p, k]
                    w0 = float(wi)
                    w1 = w0 + 1.0
                    iw = 1.0 / w1
                    fused = (tsdf[p, k] * w0 + val) * iw
                    tsdf[p, k] = fused
                    if fused < lowest:
                        lowest = fused
                    if wi < MAX_WEIGHT:
                        weight[p, k] = wi + 1
                    if use_color:
                        for ch in range(3):
                            c = (color[p, k, ch] * w0 + image[v, u, ch] * 256.0) * iw
                            color[p, k, ch] = np.uint16(c + 0.5)
                    cnt += 1
        counts[bi] = cnt
        if lowest < minval[p]:
            minval[p] = lowest
    return int(counts.sum())


@njit(cache=True, inline="always")
def voxel_slot(
    grid: np.ndarray, origin: np.ndarray, S: int, x: int, y: int, z: int
) -> tuple[int, int]:
    """(pool index, entry) of global voxel ``(x, y, z)`` in blocks of ``2^S`` voxels a side;
    pool index -1 where no block. Shifts, no divisions: this is the innermost lookup."""
    lx = x - (origin[0] << S)
    ly = y - (origin[1] << S)
    lz = z - (origin[2] << S)
    bx = lx >> S
    by = ly >> S
    bz = lz >> S
    if bx < 0 or by < 0 or bz < 0:
        return -1, 0
    if bx >= grid.shape[0] or by >= grid.shape[1] or bz >= grid.shape[2]:
        return -1, 0
    p = grid[bx, by, bz]
    if p < 0:
        return -1, 0
    m = (1 << S) - 1
    return p, (lx & m) | ((ly & m) << S) | ((lz & m) << (2 * S))


@njit(cache=True, inline="always")
def cell_corners(
    grid: np.ndarray,
    origin: np.ndarray,
    S: int,
    tsdf: np.ndarray,
    x0: int,
    y0: int,
    z0: int,
    ps: np.ndarray,
    ks: np.ndarray,
) -> bool:
    """Pool index and entry of the 8 voxels of the cell with lower corner ``(x0, y0, z0)`` into
    ``ps`` / ``ks`` (corner ``c``: ``+x`` if ``c & 1``, ``+y`` if ``c & 2``, ``+z`` if ``c & 4``);
    False when one is missing or unobserved (tsdf above ``UNSEEN_TEST``). One grid lookup
    when the cell lies in one block."""
    B = 1 << S
    m = B - 1
    lx = x0 - (origin[0] << S)
    ly = y0 - (origin[1] << S)
    lz = z0 - (origin[2] << S)
    if (lx & m) != m and (ly & m) != m and (lz & m) != m:
        bx = lx >> S
        by = ly >> S
        bz = lz >> S
        if bx < 0 or by < 0 or bz < 0:
            return False
        if bx >= grid.shape[0] or by >= grid.shape[1] or bz >= grid.shape[2]:
            return False
        p = grid[bx, by, bz]
        if p < 0:
            return False
        k0 = (lx & m) | ((ly & m) << S) | ((lz & m) << (2 * S))
        for c in range(8):
            k = k0 + (c & 1) + (((c >> 1) & 1) << S) + ((c >> 2) << (2 * S))
            if tsdf[p, k] > UNSEEN_TEST:
                return False
            ps[c] = p
            ks[c] = k
        return True
    for c in range(8):
        p, k = voxel_slot(grid, origin, S, x0 + (c & 1), y0 + ((c >> 1) & 1), z0 + (c >> 2))
        if p < 0:
            return False
        if tsdf[p, k] > UNSEEN_TEST:
            return False
        ps[c] = p
        ks[c] = k
    return True


@njit(cache=True, fastmath=True, inline="always")
def sample(
    grid: np.ndarray,
    origin: np.ndarray,
    S: int,
    tsdf: np.ndarray,
    weight: np.ndarray,
    color: np.ndarray,
    use_color: bool,
    gx: float,
    gy: float,
    gz: float,
    ps: np.ndarray,
    ks: np.ndarray,
    out_grad: np.ndarray,
    out_color: np.ndarray,
) -> tuple[bool, float]:
    """TSDF at the point ``(gx, gy, gz)`` (voxel units) by trilinear interpolation, the
    gradient of the interpolant (per voxel unit) into ``out_grad`` and, with ``use_color``, the
    trilinear colour into ``out_color``. ``(False, 0)`` when one of the 8 voxels is missing or
    unobserved. ``ps``, ``ks``: scratch, 8 int64 each."""
    x0 = int(np.floor(gx))
    y0 = int(np.floor(gy))
    z0 = int(np.floor(gz))
    if not cell_corners(grid, origin, S, tsdf, x0, y0, z0, ps, ks):
        return False, 0.0
    fx = gx - x0
    fy = gy - y0
    fz = gz - z0
    v0 = tsdf[ps[0], ks[0]]
    v1 = tsdf[ps[1], ks[1]]
    v2 = tsdf[ps[2], ks[2]]
    v3 = tsdf[ps[3], ks[3]]
    v4 = tsdf[ps[4], ks[4]]
    v5 = tsdf[ps[5], ks[5]]
    v6 = tsdf[ps[6], ks[6]]
    v7 = tsdf[ps[7], ks[7]]
    # interpolate along x, then y, then z
    a00 = v0 + (v1 - v0) * fx
    a10 = v2 + (v3 - v2) * fx
    a01 = v4 + (v5 - v4) * fx
    a11 = v6 + (v7 - v6) * fx
    b0 = a00 + (a10 - a00) * fy
    b1 = a01 + (a11 - a01) * fy
    value = b0 + (b1 - b0) * fz
    dxb0 = (v1 - v0) + ((v3 - v2) - (v1 - v0)) * fy
    dxb1 = (v5 - v4) + ((v7 - v6) - (v5 - v4)) * fy
    out_grad[0] = dxb0 + (dxb1 - dxb0) * fz
    out_grad[1] = (a10 - a00) + ((a11 - a01) - (a10 - a00)) * fz
    out_grad[2] = b1 - b0
    if use_color:
        for ch in range(3):
            out_color[ch] = 0.0
        for c in range(8):
            wc = (fx if c & 1 else 1.0 - fx) * (fy if (c >> 1) & 1 else 1.0 - fy)
            wc *= fz if c >> 2 else 1.0 - fz
            for ch in range(3):
                out_color[ch] += wc * color[ps[c], ks[c], ch]
        for ch in range(3):
            out_color[ch] *= 1.0 / 256.0
    return True, value


@njit(cache=True, fastmath=True, parallel=True)
def sample_points(
    grid: np.ndarray,
    origin: np.ndarray,
    S: int,
    tsdf: np.ndarray,
    weight: np.ndarray,
    color: np.ndarray,
    use_color: bool,
    pts: np.ndarray,
    voxel: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit normals (tsdf gradient, pointing to free space), colours and validity at points
    (False where a voxel of the point's cell is missing or unobserved)."""
    n = pts.shape[0]
    normals = np.zeros((n, 3))
    colors = np.zeros((n, 3), dtype=np.uint8)
    ok = np.zeros(n, dtype=np.bool_)
    for i in prange(n):
        grad = np.empty(3)
        col = np.empty(3)
        ps = np.empty(8, dtype=np.int64)
        ks = np.empty(8, dtype=np.int64)
        good, _ = sample(
            grid, origin, S, tsdf, weight, color, use_color,
            pts[i, 0] / voxel, pts[i, 1] / voxel, pts[i, 2] / voxel, ps, ks, grad, col,
        )  # fmt: skip
        if not good:
            continue
        g = np.sqrt(grad[0] ** 2 + grad[1] ** 2 + grad[2] ** 2)
        if g > 0.0:
            for a in range(3):
                normals[i, a] = grad[a] / g
            ok[i] = True
        if use_color:
            for ch in range(3):
                colors[i, ch] = np.uint8(min(255.0, max(0.0, col[ch] + 0.5)))
    return normals, colors, ok


@njit(cache=True)
def gather_chunk(
    grid: np.ndarray,
    origin: np.ndarray,
    S: int,
    tsdf: np.ndarray,
    weight: np.ndarray,
    start: np.ndarray,
    size: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Dense ``(size, size, size)`` tsdf (missing/unobserved = 1) and a cell mask from voxel
    ``start`` on; the mask is True at ``[i+1, j+1, k+1]`` for the cell with corner ``(i, j, k)``
    whose 8 voxels are all observed (scikit-image's marching cubes tests the far corner)."""
    vol = np.ones((size, size, size), dtype=np.float32)
    seen = np.zeros((size, size, size), dtype=np.bool_)
    for i in range(size):
        for j in range(size):
            for k in range(size):
                p, e = voxel_slot(grid, origin, S, start[0] + i, start[1] + j, start[2] + k)
                if p >= 0 and tsdf[p, e] < UNSEEN_TEST:
                    vol[i, j, k] = tsdf[p, e]
                    seen[i, j, k] = True
    mask = np.zeros((size, size, size), dtype=np.bool_)
    for i in range(1, size):
        for j in range(1, size):
            for k in range(1, size):
                good = True
                for c in range(8):
                    if not seen[i - (c & 1), j - ((c >> 1) & 1), k - (c >> 2)]:
                        good = False
                        break
                mask[i, j, k] = good
    return vol, mask
