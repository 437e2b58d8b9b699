"""Camera trajectories: Redwood ``.log``, TUM ``.txt``/``.tum`` and one 4x4 matrix per line.

All three hold camera-to-world poses (``x_w = R x_c + t``) and read into a
:class:`~meshwright.core.frames.Trajectory` (defined in ``core/frames.py`` beside
``RGBDFrame``; re-exported here).

- Redwood ``.log`` (http://redwood-data.org/indoor/fileformat.html): per pose a metadata
  line of 3 integers (frame id, frame id, frame number from 1 in a trajectory; two fragment
  ids and a count in an odometry/registration log) then the 4 rows of the matrix. The first
  integer becomes the frame id; all three are kept in ``meta["redwood_metadata"]`` so
  writing reproduces them.
- TUM RGB-D: ``timestamp tx ty tz qx qy qz qw`` lines, ``#`` comments. Poses carry their
  timestamps, so a malformed line is skipped and counted (``meta["skipped_lines"]`` ...).
- matrix lines: 16 numbers a line, row-major (12 numbers, KITTI's 3x4, are accepted too).

Files print matrices to a few digits, so a rotation block is accepted when it is orthonormal
within ``rigid_tol`` (default 1e-4) and then projected onto the nearest rotation (SVD; kept
as written when already orthonormal to 1e-12, so round trips are exact); a
matrix further from rigid (scale, shear, bad last row) raises FormatError naming the pose and
line. A quaternion is normalised when its norm is within 1 % of 1. Redwood and matrix-line
files are read strictly (a bad line shifts every later frame), TUM tolerantly.

Hand-written: three small text formats; numpy parses, scipy converts quaternions.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from meshwright.core.atomic import atomic_write
from meshwright.core.errors import FormatError, ValidationError
from meshwright.core.frames import Trajectory
from meshwright.core.transform import RigidTransform
from meshwright.io._textlines import (
    Line,
    SkipReport,
    format_float,
    parse_int,
    parse_rows,
    read_text,
    split_lines,
    tokenize,
)

__all__ = [
    "Trajectory",
    "matrix_to_pose",
    "read_matrix_lines",
    "read_redwood_log",
    "read_tum",
    "write_indexed_matrix_lines",
    "write_matrix_lines",
    "write_redwood_log",
    "write_tum",
]

RIGID_TOL = 1e-4
#: Orthonormality error below which a rotation is kept exactly as written (no projection).
EXACT_TOL = 1e-12
QUATERNION_TOL = 1e-2


def matrix_to_pose(
    matrix: Any, *, what: str = "pose", path: Any = None, rigid_tol: float = RIGID_TOL
) -> RigidTransform:
    """A (4, 4) matrix read from a file as a RigidTransform, re-orthonormalised.

    Args:
        matrix: (4, 4) float64, last row (0, 0, 0, 1).
        what: how the error message names the pose (``"pose 3 (line 16)"``).
        path: file named in the error.
        rigid_tol: largest accepted ``max |R R^T - I|`` before projection onto SO(3).

    Raises:
        FormatError: non-finite entries, a last row other than (0, 0, 0, 1), or a block
            that is not a rotation within ``rigid_tol`` (scaled, sheared or mirrored).
    """
    M = np.asarray(matrix, dtype=np.float64)
    if M.shape != (4, 4) or not np.isfinite(M).all():
        raise FormatError(f"{what}: the matrix must be 4x4 finite numbers", path=path)
    if not np.allclose(M[3], [0.0, 0.0, 0.0, 1.0], atol=1e-6):
        raise FormatError(
            f"{what}: last matrix row must be 0 0 0 1, got {M[3].tolist()}: not a rigid pose",
            path=path,
        )
    R = M[:3, :3]
    err = float(np.abs(R @ R.T - np.eye(3)).max())
    det = float(np.linalg.det(R))
    if err > rigid_tol or det <= 0:
        scale = float(np.cbrt(abs(det)))
        raise FormatError(
            f"{what} is not rigid: orthonormality error {err:.2e} (tolerance {rigid_tol:g}), "
            f"det {det:+.6f} (scale ~{scale:.6g}); expected a rotation and a translation",
            path=path,
        )
    if err <= EXACT_TOL:  # orthonormal to float precision: keep the numbers as written
        return RigidTransform(R, M[:3, 3])
    U, _, Vt = np.linalg.svd(R)
    return RigidTransform(U @ Vt, M[:3, 3])


def _numbers(line: Line, count: int, what: str, path: Any) -> np.ndarray:
    tokens = tokenize(line.text, None)
    values, ok = parse_rows([tokens], count)
    if not ok[0]:
        raise FormatError(
            f"line {line.number} ({what}) must hold {count} numbers, got {line.text[:80]!r}",
            path=path,
        )
    return values[0]


def _check_trajectory(trajectory: Any) -> Trajectory:
    if not isinstance(trajectory, Trajectory):
        raise ValidationError(f"`trajectory` must be a Trajectory, got {type(trajectory).__name__}")
    return trajectory


def _matrix_text(M: np.ndarray, rows: bool) -> str:
    cells = [format_float(v) for v in M.ravel().tolist()]
    if rows:
        return "\n".join(" ".join(cells[4 * r : 4 * r + 4]) for r in range(4)) + "\n"
    return " ".join(cells) + "\n"


# -- Redwood .log ------------------------------------------------------------------------------
def read_redwood_log(path: str | os.PathLike[str], *, rigid_tol: float = RIGID_TOL) -> Trajectory:
    """Read a Redwood ``.log`` trajectory (3 integers, then 4 matrix rows, per pose).

    Returns:
        Trajectory: camera-to-world poses, ``frame_ids`` (n,) int64 = the first metadata
        integer, no timestamps; ``meta["redwood_metadata"]`` (n, 3) as nested lists,
        ``meta["max_rotation_correction"]`` (largest entry change made by re-orthonormalising).

    Raises:
        FormatError: a line count that is not a multiple of 5 (truncated), a bad metadata
            or matrix line, or a non-rigid matrix (naming the pose and line).
    """
    lines, _ = split_lines(read_text(path, what="Redwood .log"))
    if not lines:
        raise FormatError("holds no poses (empty Redwood .log)", path=path)
    if len(lines) % 5:
        k = len(lines) // 5
        raise FormatError(
            f"pose {k} starting at line {lines[5 * k].number} is incomplete: a Redwood .log "
            "holds 5 lines a pose (3 integers, then 4 matrix rows); the file is truncated",
            path=path,
        )
    poses, metadata, max_err = [], [], 0.0
    for k in range(len(lines) // 5):
        head = lines[5 * k]
        ints = [parse_int(t) for t in tokenize(head.text, None)]
        if len(ints) != 3 or any(i is None for i in ints):
            raise FormatError(
                f"line {head.number} (metadata of pose {k}) must hold 3 integers, got "
                f"{head.text[:80]!r}",
                path=path,
            )
        M = np.stack(
            [_numbers(ln, 4, f"row of pose {k}", path) for ln in lines[5 * k + 1 : 5 * k + 5]]
        )
        pose = matrix_to_pose(
            M, what=f"pose {k} (line {head.number})", path=path, rigid_tol=rigid_tol
        )
        max_err = max(max_err, float(np.abs(M[:3, :3] - pose.R).max()))
        poses.append(pose)
        metadata.append([int(i) for i in ints if i is not None])
    return Trajectory(
        poses,
        None,
        np.array([m[0] for m in metadata], dtype=np.int64),
        {"redwood_metadata": metadata, "max_rotation_correction": max_err},
    )


def write_redwood_log(trajectory: Trajectory, path: str | os.PathLike[str]) -> None:
    """Write a Redwood ``.log`` atomically.

    Metadata lines come from ``meta["redwood_metadata"]`` when it has one triple a pose,
    else ``id id id+1`` from ``frame_ids``. Numbers are written exactly (shortest repr).
    """
    tr = _check_trajectory(trajectory)
    meta = tr.meta.get("redwood_metadata")
    ids = np.asarray(tr.frame_ids).tolist()
    if not (isinstance(meta, Sequence) and len(meta) == len(tr) and all(len(m) == 3 for m in meta)):
        meta = [[i, i, i + 1] for i in ids]
    with atomic_write(path, "w", encoding="utf-8", newline="\n") as fh:
        for m, pose in zip(meta, tr.poses, strict=True):
            fh.write(" ".join(str(int(v)) for v in m) + "\n")
            fh.write(_matrix_text(pose.as_matrix(), rows=True))


# -- TUM ---------------------------------------------------------------------------------------
def read_tum(path: str | os.PathLike[str]) -> Trajectory:
    """Read a TUM RGB-D trajectory: ``timestamp tx ty tz qx qy qz qw`` lines, ``#`` comments.

    Returns:
        Trajectory: camera-to-world poses, ``timestamps`` (n,) float64 seconds,
        ``frame_ids`` 0..n-1, and the skip report in ``meta``.

    Raises:
        FormatError: no valid pose line, or a quaternion whose norm is not 1 within 1 %
            (naming the line).
    """
    lines, total = split_lines(read_text(path, what="TUM trajectory"), comments=("#",))
    report = SkipReport(total_lines=total)
    rows = [tokenize(ln.text, None) for ln in lines]
    values, ok = parse_rows(rows, 8)
    ok &= np.isfinite(values).all(axis=1)
    for ln, r, good in zip(lines, rows, ok, strict=True):
        if not good:
            report.add(
                ln.number,
                f"expected 8 numbers 'timestamp tx ty tz qx qy qz qw', got {len(r)} fields",
            )
    if not ok.any():
        raise FormatError("holds no valid pose line 'timestamp tx ty tz qx qy qz qw'", path=path)
    data = values[ok]
    good_lines = [ln for ln, g in zip(lines, ok, strict=True) if g]
    q = data[:, 4:8]
    norms = np.linalg.norm(q, axis=1)
    bad = np.flatnonzero(np.abs(norms - 1.0) > QUATERNION_TOL)
    if bad.size:
        ln = good_lines[int(bad[0])]
        raise FormatError(
            f"line {ln.number}: quaternion norm {norms[bad[0]]:.6g} is not 1 (pose "
            f"{int(bad[0])}): not a rotation",
            path=path,
        )
    R = Rotation.from_quat(q / norms[:, None]).as_matrix()
    poses = [RigidTransform(R[i], data[i, 1:4]) for i in range(len(data))]
    return Trajectory(poses, data[:, 0].copy(), None, report.as_meta())


def write_tum(trajectory: Trajectory, path: str | os.PathLike[str]) -> None:
    """Write a TUM trajectory atomically (timestamps; ``frame_ids`` as seconds if None).

    Quaternions are written with ``qw >= 0``; numbers exactly (shortest repr).
    """
    tr = _check_trajectory(trajectory)
    stamps = tr.timestamps if tr.timestamps is not None else np.asarray(tr.frame_ids, dtype=float)
    with atomic_write(path, "w", encoding="utf-8", newline="\n") as fh:
        fh.write("# timestamp tx ty tz qx qy qz qw\n")
        for ts, pose in zip(np.asarray(stamps).tolist(), tr.poses, strict=True):
            cells = [ts, *pose.t.tolist(), *pose.as_quaternion().tolist()]
            fh.write(" ".join(format_float(v) for v in cells) + "\n")


# -- one 4x4 per line --------------------------------------------------------------------------
def read_matrix_lines(path: str | os.PathLike[str], *, rigid_tol: float = RIGID_TOL) -> Trajectory:
    """Read one camera-to-world matrix per line: 16 numbers row-major (or 12, KITTI 3x4),
    optionally after a frame index (17 fields: ``index`` then the 16 numbers, as
    :func:`write_indexed_matrix_lines` writes).

    ``#`` lines are comments. Returns a Trajectory with ``frame_ids`` the indices (0..n-1
    without them).

    Raises:
        FormatError: a line with another count of numbers, a non-rigid matrix (naming the
            pose and line), or no pose at all.
    """
    lines, _ = split_lines(read_text(path, what="matrix-lines trajectory"), comments=("#",))
    if not lines:
        raise FormatError("holds no poses", path=path)
    poses, ids = [], []
    for k, ln in enumerate(lines):
        tokens = tokenize(ln.text, None)
        if len(tokens) not in (12, 16, 17):
            raise FormatError(
                f"line {ln.number} (pose {k}) must hold 16 numbers (a 4x4 matrix, row-major), "
                f"optionally after a frame index, got {len(tokens)} fields",
                path=path,
            )
        values = _numbers(ln, len(tokens), f"pose {k}", path)
        if len(tokens) == 17:
            if not float(values[0]).is_integer() or values[0] < 0:
                raise FormatError(
                    f"line {ln.number}: the frame index must be an integer >= 0, got {tokens[0]!r}",
                    path=path,
                )
            ids.append(int(values[0]))
            values = values[1:]
        M = np.vstack([values.reshape(-1, 4), [[0.0, 0.0, 0.0, 1.0]]])[:4]
        poses.append(
            matrix_to_pose(M, what=f"pose {k} (line {ln.number})", path=path, rigid_tol=rigid_tol)
        )
    if ids and len(ids) != len(poses):
        raise FormatError(
            "mixes lines with and without a frame index (17 and 16 fields)", path=path
        )
    if ids and len(set(ids)) != len(ids):
        raise FormatError("repeats a frame index", path=path)
    return Trajectory(poses, frame_ids=np.asarray(ids, dtype=np.int64) if ids else None)


def write_matrix_lines(trajectory: Trajectory, path: str | os.PathLike[str]) -> None:
    """Write one 4x4 camera-to-world matrix per line (16 numbers, row-major), atomically."""
    tr = _check_trajectory(trajectory)
    with atomic_write(path, "w", encoding="utf-8", newline="\n") as fh:
        for pose in tr.poses:
            fh.write(_matrix_text(pose.as_matrix(), rows=False))


def write_indexed_matrix_lines(trajectory: Trajectory, path: str | os.PathLike[str]) -> None:
    """Write one line per pose, atomically: the frame id, then the 16 numbers of the
    camera-to-world 4x4, row-major (:func:`read_matrix_lines` reads it back)."""
    tr = _check_trajectory(trajectory)
    with atomic_write(path, "w", encoding="utf-8", newline="\n") as fh:
        for i, pose in zip(np.asarray(tr.frame_ids).tolist(), tr.poses, strict=True):
            fh.write(f"{int(i)} " + _matrix_text(pose.as_matrix(), rows=False))
