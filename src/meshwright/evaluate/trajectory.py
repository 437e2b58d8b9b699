"""Accuracy of an estimated camera trajectory against the ground truth: ATE and RPE.

Both take (n, 4, 4) camera-to-world poses of the same frames (``x_w = R x_c + t``), or
:class:`~meshwright.core.frames.Trajectory` objects; frames whose estimated or true pose
holds NaN (a frame tracking did not place) are left out and counted.

- **Absolute trajectory error** (Sturm et al. 2012, TUM RGB-D benchmark): the distance
  between estimated and true camera positions after aligning the two trajectories, either by
  the first pose (``align="first"``: ``T = truth_0 estimated_0^-1`` applied to every
  estimated pose, the convention of a tracker that starts at the true first pose) or by the
  least-squares rigid motion of all positions (``align="se3"``: Umeyama 1991 without scale,
  as TUM's ``evaluate_ate.py``); ``"none"`` compares as given.
- **Relative pose error**: for each pair (i, i + delta) the motion error
  ``(truth_i^-1 truth_{i+delta})^-1 (estimated_i^-1 estimated_{i+delta})``, its translation
  length (m) and rotation angle (degrees): drift per ``delta`` frames, independent of any
  alignment.

Hand-written: a few lines of numpy (no well-kept library ships both without a ROS or file
layer around them).
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np

from meshwright.core.errors import TooFewPointsError, ValidationError
from meshwright.core.frames import Trajectory

__all__ = [
    "absolute_trajectory_error",
    "align_trajectory",
    "position_errors",
    "relative_pose_error",
]

Alignment = Literal["first", "se3", "none"]


def _poses(value: Any, name: str) -> np.ndarray:
    if isinstance(value, Trajectory):
        return value.as_matrices()
    M = np.asarray(value, dtype=np.float64)
    if M.ndim != 3 or M.shape[1:] != (4, 4):
        raise ValidationError(f"`{name}` must be (n, 4, 4) camera-to-world poses, got {M.shape}")
    return M


def _pair(estimated: Any, truth: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    E, T = _poses(estimated, "estimated"), _poses(truth, "truth")
    if len(E) != len(T):
        raise ValidationError(
            f"`estimated` has {len(E)} poses but `truth` {len(T)}: both must hold the same frames"
        )
    ok = np.isfinite(E).all(axis=(1, 2)) & np.isfinite(T).all(axis=(1, 2))
    return E, T, ok


def _umeyama_rigid(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """(4, 4) rigid motion minimising ``sum |dst - (R src + t)|^2`` (Umeyama, no scale)."""
    mu_s, mu_d = src.mean(axis=0), dst.mean(axis=0)
    cov = (dst - mu_d).T @ (src - mu_s) / len(src)
    U, _, Vt = np.linalg.svd(cov)
    S = np.eye(3)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:
        S[2, 2] = -1.0
    R = U @ S @ Vt
    M = np.eye(4)
    M[:3, :3] = R
    M[:3, 3] = mu_d - R @ mu_s
    return M


def align_trajectory(estimated: Any, truth: Any, *, align: Alignment = "first") -> np.ndarray:
    """The (4, 4) world motion that takes the estimated trajectory onto the true one
    (``first``: by the first frame both have; ``se3``: Umeyama rigid fit of the positions;
    ``none``: identity). Apply it as ``M @ estimated[i]``."""
    E, T, ok = _pair(estimated, truth)
    if align not in ("first", "se3", "none"):
        raise ValidationError(f"`align` must be 'first', 'se3' or 'none', got {align!r}")
    if not ok.any():
        raise TooFewPointsError("no frame has both an estimated and a true pose")
    if align == "none":
        return np.eye(4)
    if align == "first":
        k = int(np.flatnonzero(ok)[0])
        return np.asarray(T[k] @ np.linalg.inv(E[k]))
    if ok.sum() < 3:
        raise TooFewPointsError(
            f"an se3 alignment needs at least 3 frames with both poses, got {int(ok.sum())}"
        )
    return _umeyama_rigid(E[ok, :3, 3], T[ok, :3, 3])


def position_errors(estimated: Any, truth: Any, *, align: Alignment = "first") -> np.ndarray:
    """(n,) distance of each estimated camera position from the true one after the
    alignment, metres; NaN for frames without both poses (per-frame plots)."""
    E, T, ok = _pair(estimated, truth)
    M = align_trajectory(E, T, align=align)
    err = np.full(len(E), np.nan)
    p = E[ok, :3, 3] @ M[:3, :3].T + M[:3, 3]
    err[ok] = np.linalg.norm(p - T[ok, :3, 3], axis=1)
    return err


def absolute_trajectory_error(
    estimated: Any, truth: Any, *, align: Alignment = "first"
) -> dict[str, float]:
    """Absolute trajectory error of the camera positions, metres.

    Args:
        estimated, truth: (n, 4, 4) camera-to-world poses of the same frames (or
            Trajectory); frames with a NaN pose are left out (see :func:`position_errors`
            for the per-frame errors and which frames they are).
        align: ``"first"``, ``"se3"`` or ``"none"`` (see the module docstring).

    Returns:
        dict: ``rmse``, ``mean``, ``median``, ``max`` of the position errors (all metres).

    Raises:
        ValidationError: shapes that differ; TooFewPointsError: nothing to compare.
    """
    all_err = position_errors(estimated, truth, align=align)
    err = all_err[np.isfinite(all_err)]
    return {
        "rmse": float(np.sqrt(np.mean(err**2))),
        "mean": float(err.mean()),
        "median": float(np.median(err)),
        "max": float(err.max()),
    }


def _angle_deg(R: np.ndarray) -> np.ndarray:
    cos = (np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.asarray(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def relative_pose_error(estimated: Any, truth: Any, *, delta: int = 1) -> dict[str, float]:
    """Relative pose error over ``delta`` frames.

    Args:
        estimated, truth: (n, 4, 4) camera-to-world poses of the same frames (or
            Trajectory); pairs with a NaN pose are left out.
        delta: frame distance of the compared pairs (1 = consecutive frames).

    Returns:
        dict: ``translation_rmse``, ``translation_mean``, ``translation_median``,
        ``translation_max`` (m), ``rotation_rmse_deg``, ``rotation_mean_deg``,
        ``rotation_max_deg`` and ``pairs`` (the number of pairs compared).

    Raises:
        ValidationError: shapes that differ, a bad ``delta``; TooFewPointsError: no pair.
    """
    if isinstance(delta, bool) or not isinstance(delta, (int, np.integer)) or delta < 1:
        raise ValidationError(f"`delta` must be an integer >= 1 (frames), got {delta!r}")
    E, T, ok = _pair(estimated, truth)
    i = np.flatnonzero(ok[:-delta] & ok[delta:]) if len(ok) > delta else np.zeros(0, int)
    if not i.size:
        raise TooFewPointsError(
            f"no pair of frames {delta} apart has both poses ({int(ok.sum())} of {len(ok)} "
            "frames have them)"
        )
    j = i + delta
    rel_t = np.linalg.inv(T[i]) @ T[j]
    rel_e = np.linalg.inv(E[i]) @ E[j]
    err = np.linalg.inv(rel_t) @ rel_e
    trans = np.linalg.norm(err[:, :3, 3], axis=1)
    rot = _angle_deg(err[:, :3, :3])
    return {
        "translation_rmse": float(np.sqrt(np.mean(trans**2))),
        "translation_mean": float(trans.mean()),
        "translation_median": float(np.median(trans)),
        "translation_max": float(trans.max()),
        "rotation_rmse_deg": float(np.sqrt(np.mean(rot**2))),
        "rotation_mean_deg": float(rot.mean()),
        "rotation_max_deg": float(rot.max()),
        "pairs": int(i.size),
    }
