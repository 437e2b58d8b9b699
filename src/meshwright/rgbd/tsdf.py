"""Volumetric fusion of depth frames: a sparse, coloured truncated signed distance volume.

KinectFusion (Newcombe et al. 2011) with voxel hashing's sparse storage (Niessner et al.
2013): the volume is a set of blocks of ``block^3`` voxels, allocated where a frame's
truncation band passes (the blocks that the ray segment ``depth ± trunc`` of every third
pixel in u and v crosses, as Open3D does it for every pixel), indexed by a dense, growable
grid of block indices.
Integration (numba, parallel over the blocks of the frame's band) projects each voxel centre
to its nearest pixel and fuses ``sdf = depth - z`` (along the optical axis, metres) truncated
to ``min(1, sdf / trunc)`` (voxels with ``sdf < -trunc``, depth 0 and depths beyond
``max_depth`` are left alone) by a running average of unit weight; colour is averaged with the
same weights. Raycasting (:mod:`meshwright.rgbd.raycast`) and marching cubes
(:mod:`meshwright.rgbd.marching`) read the same storage.

Storage per voxel: tsdf float32, weight uint16 (counts to 65535), colour 3 x uint16 in 1/256
of a digital number (so that a running average with a large weight still moves): 12 bytes, 6
without colour (Open3D's float32 layout: 20). Written by hand (numba): Open3D's
``VoxelBlockGrid`` is the reference and is slower on the CPU (``benchmarks/bench_tsdf.py``).

Poses are camera-to-world 4x4; a rotation that is orthonormal only to about 1e-2 (as the
7-Scenes poses, 3e-4) is made orthonormal (nearest rotation by SVD) before use.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from meshwright.core.checks import check_positive
from meshwright.core.errors import ValidationError
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.rgbd import _tsdf_kernels as kern
from meshwright.rgbd.raycast import RaycastMaps, raycast_volume

__all__ = ["RaycastMaps", "TSDFVolume", "check_intrinsics", "check_pose"]

# OpenMP threads that sleep at the end of a parallel kernel instead of spinning: on a machine
# whose cores are shared (2 cores, other processes) spinning threads stall every barrier by
# a time slice (integration at 15 instead of 28 frames/s here). Read when numba first starts
# its thread pool; a value set by the user wins.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

ALLOC_STRIDE = 3  # every 3rd pixel in u and v places blocks (5-15 mm apart; blocks: 64 mm)
GRID_MARGIN = 8  # blocks added on each side when the block-index grid grows
POSE_TOL = 1e-2


def check_intrinsics(K: Any) -> tuple[float, float, float, float]:
    """``(fx, fy, cx, cy)`` of a 3x3 pinhole matrix, or ValidationError."""
    try:
        arr = np.asarray(K, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValidationError("`K` must be a 3x3 intrinsic matrix of numbers") from None
    if arr.shape != (3, 3):
        raise ValidationError(f"`K` must be a 3x3 intrinsic matrix, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValidationError("`K` contains non-finite values (NaN or inf)")
    fx, fy, cx, cy = arr[0, 0], arr[1, 1], arr[0, 2], arr[1, 2]
    if not (fx > 0 and fy > 0):
        raise ValidationError(f"`K` must have positive focal lengths, got fx={fx:g}, fy={fy:g}")
    if arr[0, 1] != 0 or np.any(arr[2] != (0.0, 0.0, 1.0)) or arr[1, 0] != 0:
        raise ValidationError(
            "`K` must be [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] (no skew), got " + str(arr.tolist())
        )
    return float(fx), float(fy), float(cx), float(cy)


def check_pose(cam_to_world: Any, name: str = "cam_to_world") -> np.ndarray:
    """A finite camera-to-world 4x4 with a (re-orthonormalised) rotation, or ValidationError."""
    try:
        T = np.array(cam_to_world, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValidationError(f"`{name}` must be a 4x4 matrix of numbers") from None
    if T.shape != (4, 4):
        raise ValidationError(f"`{name}` must be a 4x4 camera-to-world matrix, got {T.shape}")
    if not np.all(np.isfinite(T)):
        raise ValidationError(f"`{name}` contains non-finite values (NaN or inf)")
    if np.abs(T[3] - (0.0, 0.0, 0.0, 1.0)).max() > 1e-9:
        raise ValidationError(f"`{name}` must end with the row [0, 0, 0, 1], got {T[3].tolist()}")
    R = T[:3, :3]
    err = float(np.abs(R @ R.T - np.eye(3)).max())
    if err > POSE_TOL or np.linalg.det(R) <= 0:
        raise ValidationError(
            f"`{name}` must hold a rotation (R R^T = I, det +1); orthonormality error "
            f"{err:.2e}, det {np.linalg.det(R):+.4f}"
        )
    if err > 1e-12:
        U, _, Vt = np.linalg.svd(R)
        T[:3, :3] = U @ Vt
    return T


def _check_depth(depth: Any) -> np.ndarray:
    arr = np.asarray(depth)
    if arr.ndim != 2 or arr.shape[0] < 1 or arr.shape[1] < 1:
        raise ValidationError(f"`depth` must be an (h, w) image, got shape {arr.shape}")
    if not np.issubdtype(arr.dtype, np.floating):
        raise ValidationError(
            f"`depth` must be float metres (0 = invalid), got {arr.dtype}; divide raw sensor "
            "values by the depth scale (1000 for millimetres) first"
        )
    d = np.ascontiguousarray(arr, dtype=np.float32)
    if not np.all(np.isfinite(d)):
        d = np.where(np.isfinite(d), d, np.float32(0.0))  # NaN / inf = no measurement
    if d.size and d.min() < 0:
        raise ValidationError(f"`depth` must be >= 0 metres, got minimum {float(d.min()):g}")
    return d


class TSDFVolume:
    """A sparse truncated signed distance volume with colour, fused frame by frame.

    A stateful accumulator (the documented exception to the frozen data classes):
    :meth:`integrate` changes it in place.

    Args:
        voxel: voxel edge, metres.
        trunc: truncation distance, metres (default ``5 * voxel``).
        color: keep a colour per voxel.
        block: voxels per block edge, a power of two (blocks of ``block^3`` voxels are
            allocated as needed; lookups shift instead of dividing).
        max_depth: depths beyond this (metres) are not fused.

    Example:
        >>> vol = TSDFVolume(0.01)
        >>> depth = np.full((48, 64), 1.0, dtype=np.float32)
        >>> K = np.array([[50.0, 0, 31.5], [0, 50.0, 23.5], [0, 0, 1]])
        >>> vol.integrate(depth, K, np.eye(4)) > 0
        True
        >>> maps = vol.raycast(K, np.eye(4), 64, 48)
        >>> bool(abs(maps.depth[24, 32] - 1.0) < 0.005)
        True
    """

    def __init__(
        self,
        voxel: float = 0.008,
        *,
        trunc: float | None = None,
        color: bool = True,
        block: int = 8,
        max_depth: float = 4.0,
    ) -> None:
        self.voxel = check_positive(voxel, "voxel")
        self.trunc = 5.0 * self.voxel if trunc is None else check_positive(trunc, "trunc")
        if self.trunc < self.voxel:
            raise ValidationError(
                f"`trunc` ({self.trunc:g}) must be at least one voxel ({self.voxel:g})"
            )
        if (
            isinstance(block, bool)
            or not isinstance(block, (int, np.integer))
            or int(block) not in (2, 4, 8, 16, 32)
        ):
            raise ValidationError(f"`block` must be one of 2, 4, 8, 16, 32 voxels, got {block!r}")
        self.block = int(block)
        self._shift = self.block.bit_length() - 1
        self.max_depth = check_positive(max_depth, "max_depth")
        self.color = bool(color)
        self.n_frames = 0
        b3 = self.block**3
        cap = 256
        self._n = 0
        self._coords = np.zeros((cap, 3), dtype=np.int64)
        self._tsdf = np.full((cap, b3), kern.UNSEEN, dtype=np.float32)
        self._weight = np.zeros((cap, b3), dtype=np.uint16)
        self._minval = np.full(cap, 2.0, dtype=np.float32)
        self._color = np.zeros((cap, b3, 3) if self.color else (1, 1, 3), dtype=np.uint16)
        self._grid: np.ndarray = np.full((1, 1, 1), -1, dtype=np.int32)
        self._stamp: np.ndarray = np.zeros((1, 1, 1), dtype=np.int32)
        self._origin = np.zeros(3, dtype=np.int64)
        self._empty_image = np.zeros((1, 1, 3), dtype=np.uint8)

    # ------------------------------------------------------------------ properties
    @property
    def n_blocks(self) -> int:
        """Allocated blocks."""
        return self._n

    @property
    def block_size(self) -> float:
        """Block edge, metres."""
        return self.block * self.voxel

    @property
    def memory_bytes(self) -> int:
        """Bytes held by the voxel pools and the block-index grid (allocated capacity)."""
        arrays = (
            self._coords, self._tsdf, self._weight, self._color, self._minval, self._grid,
            self._stamp,
        )  # fmt: skip
        return int(sum(a.nbytes for a in arrays))

    def __repr__(self) -> str:
        return (
            f"TSDFVolume(voxel={self.voxel:g}, trunc={self.trunc:g}, blocks={self._n}, "
            f"frames={self.n_frames}, memory={self.memory_bytes / 2**20:.1f} MiB)"
        )

    # ------------------------------------------------------------------ storage
    def _ensure_grid(self, lo: np.ndarray, hi: np.ndarray) -> None:
        """Grow the block-index grid to hold block coordinates ``lo..hi`` (inclusive)."""
        o = self._origin
        end = o + np.array(self._grid.shape)
        if np.all(lo >= o) and np.all(hi < end):
            return
        if self._n == 0 and self._grid.size == 1:
            new_lo, new_hi = lo - GRID_MARGIN, hi + GRID_MARGIN + 1
        else:
            new_lo = np.minimum(o, lo - GRID_MARGIN)
            new_hi = np.maximum(end, hi + GRID_MARGIN + 1)
        shape = tuple(int(s) for s in new_hi - new_lo)
        from meshwright.core.resources import check_memory

        check_memory(
            8.0 * float(np.prod(shape)),
            option=f"--voxel {self.voxel:g}",
            what=f"the block index of a {shape[0]}x{shape[1]}x{shape[2]}-block volume",
            advice="use larger voxels or a smaller max_depth",
        )
        grid = np.full(shape, -1, dtype=np.int32)
        stamp = np.zeros(shape, dtype=np.int32)
        s = o - new_lo
        g = self._grid.shape
        if self._n:
            grid[s[0] : s[0] + g[0], s[1] : s[1] + g[1], s[2] : s[2] + g[2]] = self._grid
            stamp[s[0] : s[0] + g[0], s[1] : s[1] + g[1], s[2] : s[2] + g[2]] = self._stamp
        self._grid, self._stamp, self._origin = grid, stamp, new_lo.astype(np.int64)

    def _reserve(self, n: int) -> None:
        cap = self._tsdf.shape[0]
        if n <= cap:
            return
        new = max(n, 2 * cap)
        from meshwright.core.resources import check_memory

        per_block = self.block**3 * (12 if self.color else 6)
        check_memory(
            float(new * per_block),
            option=f"--voxel {self.voxel:g}",
            what=f"a TSDF volume of {new} blocks",
            advice="use larger voxels or a smaller max_depth",
        )
        b3 = self.block**3
        self._coords = _grown(self._coords, new, 0)
        self._tsdf = _grown(self._tsdf, new, kern.UNSEEN)
        self._weight = _grown(self._weight, new, 0)
        self._minval = _grown(self._minval, new, 2.0)
        if self.color:
            self._color = _grown(self._color, new, 0)
        assert self._tsdf.shape == (new, b3)

    def _allocate(self, depth: np.ndarray, fxyc: tuple[float, ...], T: np.ndarray) -> np.ndarray:
        """Allocate the blocks of this frame's truncation band; returns their pool indices."""
        fx, fy, cx, cy = fxyc
        near, far, lo_w, hi_w = kern.band_segments(
            depth, T[:3, :3], T[:3, 3].copy(), fx, fy, cx, cy, ALLOC_STRIDE, self.max_depth,
            self.trunc,
        )  # fmt: skip
        if len(near) == 0:
            return np.zeros(0, dtype=np.int64)
        bs = self.block_size
        lo = np.floor(lo_w / bs).astype(np.int64)
        hi = np.floor(hi_w / bs).astype(np.int64)
        self._ensure_grid(lo, hi)
        self.n_frames += 1
        frame = self.n_frames
        cells = kern.touched_cells(
            near, far, bs, self._origin, np.array(self._grid.shape, dtype=np.int64),
            self._stamp, frame,
        )  # fmt: skip
        flat = self._grid.reshape(-1)
        idx = flat[cells].astype(np.int64)
        new = idx < 0
        n_new = int(new.sum())
        if n_new:
            self._reserve(self._n + n_new)
            fresh = np.arange(self._n, self._n + n_new, dtype=np.int64)
            idx[new] = fresh
            flat[cells[new]] = fresh.astype(np.int32)
            g = self._grid.shape
            ijk = np.column_stack(np.unravel_index(cells[new], g))
            self._coords[fresh] = ijk + self._origin
            self._n += n_new
        return idx

    # ------------------------------------------------------------------ fusion
    def integrate(self, depth: Any, K: Any, cam_to_world: Any, color: Any = None) -> int:
        """Fuse one frame; returns the number of voxels updated.

        Args:
            depth: (h, w) float depth along the optical axis, metres; 0 (or NaN) = invalid.
            K: 3x3 intrinsics of the depth image (OpenCV convention).
            cam_to_world: 4x4 camera-to-world pose.
            color: (h, w, 3) uint8 RGB registered to ``depth``, or None (the colours are not
                updated, but the weights grow: give every frame its colour, or none). Ignored
                by a volume made with ``color=False``.

        Raises:
            ValidationError: bad shapes, dtypes, non-finite pose or intrinsics.
        """
        d = _check_depth(depth)
        fxyc = check_intrinsics(K)
        T = check_pose(cam_to_world)
        use_color = False
        image = self._empty_image
        if color is not None and self.color:
            c = np.asarray(color)
            if c.shape != (*d.shape, 3):
                raise ValidationError(
                    f"`color` must be (h, w, 3) = {(*d.shape, 3)} like `depth`, got {c.shape}"
                )
            if c.dtype != np.uint8:
                raise ValidationError(f"`color` must be uint8 RGB, got {c.dtype}")
            image = np.ascontiguousarray(c)
            use_color = True
        active = self._allocate(d, fxyc, T)
        if len(active) == 0:
            return 0
        Rwc = np.ascontiguousarray(T[:3, :3].T)
        twc = -Rwc @ T[:3, 3]
        fx, fy, cx, cy = fxyc
        return int(
            kern.integrate_blocks(
                active,
                self._coords,
                self._tsdf,
                self._weight,
                self._color,
                self._minval,
                d,
                image,
                use_color,
                Rwc,
                twc,
                fx,
                fy,
                cx,
                cy,
                self.voxel,
                self.block,
                self.trunc,
                self.max_depth,
            )
        )

    # ------------------------------------------------------------------ reading
    def raycast(
        self,
        K: Any,
        cam_to_world: Any,
        width: int,
        height: int,
        *,
        min_depth: float = 0.2,
        max_depth: float = 4.0,
    ) -> RaycastMaps:
        """Render the zero level seen by a camera: depth, vertex, normal and colour maps.

        Args:
            K: 3x3 intrinsics of the rendered image (scale it for a smaller image).
            cam_to_world: 4x4 camera-to-world pose.
            width, height: image size, pixels.
            min_depth, max_depth: search range along the optical axis, metres.

        Returns:
            :class:`RaycastMaps` in the camera frame of ``cam_to_world``.
        """
        return raycast_volume(
            self, check_intrinsics(K), check_pose(cam_to_world), width, height,
            min_depth=min_depth, max_depth=max_depth,
        )  # fmt: skip

    def extract_mesh(self) -> Mesh:
        """Marching cubes at the zero level over cells whose 8 voxels were all observed.

        Vertices are welded (shared between neighbouring cells), coloured from the volume
        (when it keeps colour), with normals from the tsdf gradient; faces are oriented
        counter-clockwise seen from the free side. Unit: metres.
        """
        from meshwright.rgbd.marching import extract_mesh

        return extract_mesh(self)

    def extract_cloud(self) -> PointCloud:
        """The zero-level points (the mesh's vertices) with normals and colours."""
        from meshwright.rgbd.marching import extract_cloud

        return extract_cloud(self)

    # internal accessors for the readers
    def _state(self) -> tuple[np.ndarray, ...]:
        n = self._n
        return (
            self._grid,
            self._origin,
            self._tsdf[: max(n, 1)],
            self._weight[: max(n, 1)],
            self._color if not self.color else self._color[: max(n, 1)],
            self._coords[:n],
        )


def _grown(a: np.ndarray, n: int, fill: float | int) -> np.ndarray:
    out = np.full((n, *a.shape[1:]), fill, dtype=a.dtype)
    out[: a.shape[0]] = a
    return out
