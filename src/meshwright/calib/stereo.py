"""Stereo rig calibration from board views seen by two cameras (seed 003), with OpenCV.

Each camera is first calibrated on its own (:func:`meshwright.calib.mono.calibrate_detections`,
with its view rejection), then ``cv2.stereoCalibrateExtended`` estimates the rotation R and
translation T from the left to the right camera frame (``x_r = R x_l + T``) together with the
board poses, keeping the intrinsics fixed (``CALIB_FIX_INTRINSIC``, OpenCV's advice) or, with
``refine_intrinsics``, refining them from the mono values. Pairs whose RMS exceeds
``reject_factor`` x the median pair RMS (or ``max_rms``) are dropped one at a time, the worst
first, and the rig recalibrated.

OpenCV gives no precision for R and T, so it is computed here (hand-written, a few lines, no
library offers it): the Jacobian of all reprojections (both cameras, every used pair) with
respect to (rotation vector of R, T, and each board pose) is assembled from the analytic
derivatives of ``cv2.projectPoints`` and ``cv2.composeRT``; then
``Q = sigma0^2 (J^T J)^-1`` with ``sigma0^2 = v^T v / (observations - parameters)``. The
intrinsics are held fixed in it, so the covariance is conditional on them (with
``refine_intrinsics`` slightly optimistic). The baseline ``|T|`` gets its standard deviation
by propagation: ``sigma_b^2 = u^T Q_T u``, ``u = T / |T|``.

The cameras come out in meshwright's convention with the left camera as the world: left at
the identity pose, right with ``R``, ``t = T``; so ``right.center`` = ``-R^T T`` and the
baseline is ``|T|``, in the board's unit (metres) and in squares.

The detectors may number a grid from any of its symmetric corners (see
:mod:`meshwright.calib.board`); where a pair's two numberings disagree (a board turned by about
90 deg), the right image's points are renumbered to agree with the rig implied by the other
pairs before stereoCalibrate runs, and the result lists those images in ``renumbered``.

A pair where either image's size differs from that of most of its camera's images (a stray
photo) is dropped with a warning naming it, or refused with ``strict``; the result lists the
dropped pairs in ``skipped``.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from meshwright.calib.board import (
    CalibrationBoard,
    PatternDetection,
    detect_patterns,
    grid_symmetries,
)
from meshwright.calib.mono import (
    CalibrationResult,
    _check_options,
    calibrate_detections,
    coverage_grid,
    flags_value,
    parse_calibration_flags,
)
from meshwright.calib.selection import (
    RejectedView,
    drop_odd_pairs,
    fit_rejecting_worst,
    rejected_listing,
)
from meshwright.core.camera import Camera
from meshwright.core.checks import frozen
from meshwright.core.errors import DegenerateGeometryError, TooFewPointsError, ValidationError
from meshwright.core.progress import status
from meshwright.core.transform import RigidTransform
from meshwright.report.metrics import quantity

_Pair = tuple[PatternDetection, PatternDetection]
"""A left and a right detection of one board pose."""


@dataclass(frozen=True, eq=False)
class StereoPairView:
    """One board pose seen by both cameras and used in the stereo calibration.

    Attributes:
        left_name, right_name: the two images.
        rms_left, rms_right: reprojection RMS in each camera, px.
        rms: RMS over both, px.
        pose: board to left camera, ``x_l = R x_b + t`` (metres).
        residuals_left, residuals_right: (n, 2) float64 projected minus detected, px.
        points_left, points_right: (n, 2) float64 detected points, px, in the order of the
            residuals (the right ones as renumbered), or None where not given.
    """

    left_name: str
    right_name: str
    rms_left: float
    rms_right: float
    rms: float
    pose: RigidTransform
    residuals_left: np.ndarray
    residuals_right: np.ndarray
    points_left: np.ndarray | None = None
    points_right: np.ndarray | None = None

    def __post_init__(self) -> None:
        for attr in ("residuals_left", "residuals_right", "points_left", "points_right"):
            value = getattr(self, attr)
            if value is not None:
                object.__setattr__(self, attr, frozen(np.asarray(value, np.float64)))

    @property
    def name(self) -> str:
        """``left | right`` image names."""
        return f"{self.left_name} | {self.right_name}"


@dataclass(frozen=True, eq=False)
class StereoCalibrationResult:
    """A calibrated stereo rig and its precision.

    Attributes:
        left_camera: the left camera (identity pose: the world frame), named ``"left"``.
        right_camera: the right camera, named ``"right"``, posed by ``R``, ``t = T``.
        R: (3, 3) float64 rotation from the left to the right camera frame.
        T: (3,) float64 translation from the left to the right camera frame, metres.
        E: (3, 3) float64 essential matrix (OpenCV's, ``[T]x R``).
        F: (3, 3) float64 fundamental matrix (pixels, distortion-free coordinates).
        rms: reprojection RMS over both cameras and all used pairs, px.
        pairs: the used pairs in input order.
        rejected: the pairs left out, with their reasons.
        left, right: the single-camera calibrations (the starting intrinsics).
        covariance: (6, 6) float64 covariance of (rotation vector of R in rad, T in metres),
            conditional on the intrinsics.
        sigma0: a-posteriori standard deviation of one image coordinate, px.
        refine_intrinsics: whether stereoCalibrate refined the intrinsics.
        flags: the canonical flag names used.
        renumbered: right images whose point numbering was changed to match the left one
            (a board turned by about 90 deg; see the module docstring).
        skipped: pairs dropped before calibrating because an image's size differs from that
            of most of its camera's images.
    """

    left_camera: Camera
    right_camera: Camera
    R: np.ndarray
    T: np.ndarray
    E: np.ndarray
    F: np.ndarray
    rms: float
    pairs: tuple[StereoPairView, ...]
    rejected: tuple[RejectedView, ...]
    left: CalibrationResult
    right: CalibrationResult
    covariance: np.ndarray
    sigma0: float
    refine_intrinsics: bool
    flags: tuple[str, ...]
    renumbered: tuple[str, ...] = ()
    skipped: tuple[RejectedView, ...] = ()

    def __post_init__(self) -> None:
        for attr in ("R", "T", "E", "F", "covariance"):
            object.__setattr__(self, attr, frozen(np.asarray(getattr(self, attr), np.float64)))

    @property
    def board(self) -> CalibrationBoard:
        return self.left.board

    @property
    def cameras(self) -> tuple[Camera, Camera]:
        """(left, right) cameras, for :func:`meshwright.io.cameras.write_cameras`."""
        return self.left_camera, self.right_camera

    @property
    def baseline(self) -> float:
        """Distance between the projection centres, ``|T|``, metres."""
        return float(np.linalg.norm(self.T))

    @property
    def baseline_squares(self) -> float:
        """The baseline in board squares (circle spacings)."""
        return self.baseline / self.board.square

    @property
    def baseline_std(self) -> float:
        """Standard deviation of the baseline, metres (conditional on the intrinsics)."""
        u = self.T / self.baseline
        return float(math.sqrt(max(float(u @ self.covariance[3:, 3:] @ u), 0.0)))

    @property
    def rotation_angle(self) -> float:
        """Angle of the rotation between the cameras, degrees."""
        return float(np.degrees(np.linalg.norm(cv2.Rodrigues(np.array(self.R))[0])))

    @property
    def rotation_vector(self) -> np.ndarray:
        """(3,) rotation vector of R, rad (the parameters of ``rotation_std``)."""
        return cv2.Rodrigues(np.asarray(self.R))[0].ravel()

    @property
    def rotation_std(self) -> np.ndarray:
        """(3,) standard deviations of the rotation vector of R, rad."""
        return np.sqrt(np.clip(np.diag(self.covariance)[:3], 0.0, None))

    @property
    def translation_std(self) -> np.ndarray:
        """(3,) standard deviations of T, metres."""
        return np.sqrt(np.clip(np.diag(self.covariance)[3:], 0.0, None))

    @property
    def per_pair_rms(self) -> np.ndarray:
        """(n_pairs,) float64 RMS of each used pair over both cameras, px."""
        return np.array([p.rms for p in self.pairs], dtype=np.float64)

    def image_points(self, side: str) -> list[np.ndarray]:
        """(n, 2) detected points, px, of each used pair in the ``"left"`` or ``"right"``
        camera's image ((0, 2) where not given)."""
        found = [p.points_left if side == "left" else p.points_right for p in self.pairs]
        return [np.zeros((0, 2)) if p is None else p for p in found]

    def coverage(self, side: str) -> np.ndarray:
        """(rows, cols) bool cells of :data:`meshwright.calib.mono.COVERAGE_GRID` holding a
        corner of a used pair in the ``"left"`` or ``"right"`` camera's images."""
        cam = self.left_camera if side == "left" else self.right_camera
        return coverage_grid(self.image_points(side), (cam.width, cam.height))

    def metrics(self) -> dict[str, Any]:
        """The rig's numbers for ``metrics.json``: both cameras and the stereo block."""

        def cam_block(cam: Camera, mono: CalibrationResult) -> dict[str, Any]:
            block = mono.metrics()
            block["intrinsics"] = {
                k: quantity(getattr(cam, k), "px") for k in ("fx", "fy", "cx", "cy")
            }
            block["distortion"] = dict(
                zip(("k1", "k2", "p1", "p2", "k3"), cam.dist.tolist(), strict=True)
            )
            return block

        return {
            "left": cam_block(self.left_camera, self.left),
            "right": cam_block(self.right_camera, self.right),
            "stereo": {
                "rms": quantity(self.rms, "px"),
                "sigma0": quantity(self.sigma0, "px"),
                "baseline": quantity(self.baseline, "m"),
                "baseline_std": quantity(self.baseline_std, "m"),
                "baseline_squares": self.baseline_squares,
                "rotation_angle": quantity(self.rotation_angle, "deg"),
                "R": self.R,
                "T": quantity(self.T, "m"),
                "T_std": quantity(self.translation_std, "m"),
                "rotation_std": quantity(self.rotation_std, "rad"),
                "refine_intrinsics": self.refine_intrinsics,
                "flags": list(self.flags),
                "renumbered": list(self.renumbered),
                "n_pairs": {
                    "used": len(self.pairs),
                    "rejected": len(self.rejected),
                    "skipped": len(self.skipped),
                    "total": len(self.pairs) + len(self.rejected) + len(self.skipped),
                },
                "pairs": [
                    {
                        "name": p.name,
                        "rms": quantity(p.rms, "px"),
                        "rms_left": quantity(p.rms_left, "px"),
                        "rms_right": quantity(p.rms_right, "px"),
                    }
                    for p in self.pairs
                ],
                "rejected": [
                    {"name": r.name, "reason": r.reason, "rms": quantity(r.rms, "px")}
                    for r in self.rejected
                ],
                "skipped": [{"name": r.name, "reason": r.reason} for r in self.skipped],
            },
        }

    def summary(self, *, worst: int = 3) -> str:
        """A few lines for the terminal: baseline, RMS, worst and rejected pairs."""
        lines = [
            f"baseline {self.baseline:.5f} ± {self.baseline_std:.5f} m "
            f"({self.baseline_squares:.3f} squares of {self.board.square:g} m), rotation "
            f"{self.rotation_angle:.3f} deg",
            f"T = {np.array2string(self.T, precision=5)} m",
            f"stereo RMS {self.rms:.4f} px over {len(self.pairs)} pairs "
            f"({len(self.rejected)} rejected"
            + (f", {len(self.skipped)} skipped" if self.skipped else "")
            + f"), sigma0 {self.sigma0:.4f} px",
        ]
        for side, cam in (("left", self.left_camera), ("right", self.right_camera)):
            lines.append(
                f"{side}: fx={cam.fx:.3f} fy={cam.fy:.3f} cx={cam.cx:.3f} cy={cam.cy:.3f} px, "
                f"k1={cam.dist[0]:.5g}"
            )
        order = np.argsort(-self.per_pair_rms)[:worst]
        lines.append(
            "worst pairs: "
            + ", ".join(f"{self.pairs[i].name} {self.pairs[i].rms:.3f} px" for i in order)
        )
        lines.extend(f"rejected {r.name}: {r.reason}" for r in self.rejected)
        lines.extend(f"skipped {r.name}: {r.reason}" for r in self.skipped)
        return "\n".join(lines)


def _project_with_jacobian(
    obj: np.ndarray, rvec: np.ndarray, tvec: np.ndarray, cam: Camera
) -> tuple[np.ndarray, np.ndarray]:
    """(n, 2) projections and the (2n, 6) Jacobian w.r.t. (rvec, tvec), rows u0, v0, u1, ..."""
    uv, jac = cv2.projectPoints(
        obj.reshape(-1, 1, 3),
        rvec.reshape(3, 1),
        tvec.reshape(3, 1),
        np.array(cam.K),
        np.array(cam.dist),
    )
    return uv.reshape(-1, 2), np.asarray(jac)[:, :6]


def stereo_jacobian(
    obj: np.ndarray,
    rvecs: np.ndarray,
    tvecs: np.ndarray,
    rvec_lr: np.ndarray,
    T: np.ndarray,
    left: Camera,
    right: Camera,
) -> tuple[np.ndarray, np.ndarray]:
    """Projections and Jacobian of a rig's reprojections (intrinsics fixed).

    Args:
        obj: (m, 3) board points, metres.
        rvecs, tvecs: (n, 3) board-to-left poses (rotation vectors, rad; metres).
        rvec_lr, T: (3,) left-to-right rotation vector and translation.
        left, right: the cameras' intrinsics and distortion.

    Returns:
        projections (n, 2, m, 2) float64 px (view, camera, point, uv) and the Jacobian
        (n * 2 * m * 2, 6 + 6 n) float64 in the same row order, columns (rvec_lr, T,
        rvec_0, tvec_0, rvec_1, ...).
    """
    n, m = len(rvecs), len(obj)
    proj = np.empty((n, 2, m, 2))
    J = np.zeros((n, 2, 2 * m, 6 + 6 * n))
    r2 = np.asarray(rvec_lr, np.float64).reshape(3, 1)
    t2 = np.asarray(T, np.float64).reshape(3, 1)
    for i in range(n):
        r1 = rvecs[i].reshape(3, 1)
        t1 = tvecs[i].reshape(3, 1)
        proj[i, 0], jl = _project_with_jacobian(obj, r1, t1, left)
        J[i, 0, :, 6 + 6 * i : 12 + 6 * i] = jl
        r3, t3, dr3dr1, dr3dt1, dr3dr2, dr3dt2, dt3dr1, dt3dt1, dt3dr2, dt3dt2 = cv2.composeRT(
            r1, t1, r2, t2
        )
        proj[i, 1], jr = _project_with_jacobian(obj, np.asarray(r3), np.asarray(t3), right)
        d_pose = np.block([[dr3dr1, dr3dt1], [dt3dr1, dt3dt1]])  # d(r3, t3) / d(r1, t1)
        d_rig = np.block([[dr3dr2, dr3dt2], [dt3dr2, dt3dt2]])  # d(r3, t3) / d(r2, t2)
        J[i, 1, :, :6] = jr @ d_rig
        J[i, 1, :, 6 + 6 * i : 12 + 6 * i] = jr @ d_pose
    return proj, J.reshape(n * 2 * 2 * m, 6 + 6 * n)


@dataclass(frozen=True, eq=False)
class _StereoFit:
    R: np.ndarray
    T: np.ndarray
    E: np.ndarray
    F: np.ndarray
    left: Camera
    right: Camera
    rvecs: np.ndarray
    tvecs: np.ndarray
    residuals: np.ndarray  # (n, 2, m, 2)
    per_pair: np.ndarray  # (n, 3): left, right, both
    rms: float


def _stereo_fit(
    obj: np.ndarray,
    left_pts: list[np.ndarray],
    right_pts: list[np.ndarray],
    left: Camera,
    right: Camera,
    size: tuple[int, int],
    flag_value: int,
) -> _StereoFit:
    n = len(left_pts)
    objs = [np.ascontiguousarray(obj, dtype=np.float64).reshape(-1, 1, 3)] * n
    lp = [np.ascontiguousarray(p, dtype=np.float64).reshape(-1, 1, 2) for p in left_pts]
    rp = [np.ascontiguousarray(p, dtype=np.float64).reshape(-1, 1, 2) for p in right_pts]
    try:
        out = cv2.stereoCalibrateExtended(
            objs,
            lp,
            rp,
            np.array(left.K),
            np.array(left.dist).reshape(5, 1),
            np.array(right.K),
            np.array(right.dist).reshape(5, 1),
            size,
            np.eye(3),
            np.zeros((3, 1)),
            flags=flag_value,
        )
    except cv2.error as exc:
        msg = str(exc).strip().splitlines()[-1] if str(exc).strip() else "unknown error"
        raise DegenerateGeometryError(
            f"stereo calibration failed in OpenCV ({msg}); check that both image lists show "
            "the same board poses in the same order"
        ) from None
    _, K1, D1, K2, D2, R, T, E, F, rvecs, tvecs, _ = out
    arrays = [np.asarray(a, dtype=np.float64) for a in (K1, D1, K2, D2, R, T, E, F)]
    if not all(np.all(np.isfinite(a)) for a in arrays):
        raise DegenerateGeometryError("stereo calibration diverged (non-finite result)")
    K1, D1, K2, D2, R, T, E, F = arrays
    cam_l = left.replace(K=K1, dist=D1.ravel()[:5], R=np.eye(3), t=np.zeros(3), name="left")
    R_ortho = cv2.Rodrigues(cv2.Rodrigues(R)[0])[0]
    cam_r = right.replace(K=K2, dist=D2.ravel()[:5], R=R_ortho, t=T.ravel(), name="right")
    rv = np.asarray(rvecs, dtype=np.float64).reshape(-1, 3)
    tv = np.asarray(tvecs, dtype=np.float64).reshape(-1, 3)
    observed = np.stack([np.stack([a, b]) for a, b in zip(left_pts, right_pts, strict=True)])
    res = np.empty_like(observed)
    for i in range(n):
        board_to_left = RigidTransform(cv2.Rodrigues(rv[i])[0], tv[i])
        pts_l = board_to_left.apply(obj)
        res[i, 0] = cam_l.project(pts_l) - observed[i, 0]
        res[i, 1] = cam_r.project(pts_l) - observed[i, 1]
    if not np.all(np.isfinite(res)):
        raise DegenerateGeometryError(
            "stereo calibration put a board behind a camera; check that the left and right "
            "image lists are in the same order"
        )
    sq = np.sum(res * res, axis=(2, 3))  # (n, 2)
    m = len(obj)
    per_pair = np.column_stack([np.sqrt(sq / m), np.sqrt(sq.sum(axis=1) / (2 * m))])
    rms = float(np.sqrt(sq.sum() / (2 * m * n)))
    return _StereoFit(R_ortho, T.ravel(), E, F, cam_l, cam_r, rv, tv, res, per_pair, rms)


_NUMBERING_TOL_DEG = 5.0
"""A pair whose left-to-right rotation (from the single-camera poses) differs from the rig's
by more than this is checked for a different numbering of the right image's points."""


def _align_numbering(
    candidates: list[tuple[PatternDetection, PatternDetection]],
    mono_l: CalibrationResult,
    mono_r: CalibrationResult,
    board: CalibrationBoard,
) -> tuple[list[tuple[PatternDetection, PatternDetection]], tuple[str, ...]]:
    """Renumber the right points of pairs whose numbering disagrees with the left one.

    The detectors number a grid from whichever corner they start at; a board turned by about
    90 deg can be numbered differently in the two images, which breaks the pair. The
    left-to-right transform implied by each pair's single-camera poses is compared with the
    medoid over all pairs (the one with the smallest median rotation distance to the
    others); where it differs by more than 5 deg, each symmetry of the grid is tried on the
    right points (pose by ``cv2.solvePnP``, IPPE) and the one that agrees best is kept.
    """
    if len(candidates) < 2 or board.kind == "acircles":
        return candidates, ()
    pose_l = {v.name: v.pose for v in mono_l.views}
    pose_r = {v.name: v.pose for v in mono_r.views}
    rels = [pose_r[dr.name] @ pose_l[dl.name].inverse() for dl, dr in candidates]
    dist = np.array([[(a.inverse() @ b).rotation_angle() for b in rels] for a in rels])
    ref_inv = rels[int(np.argmin(np.median(dist, axis=1)))].inverse()
    tol = math.radians(_NUMBERING_TOL_DEG)
    obj = np.asarray(board.object_points())
    K = np.array(mono_r.camera.K)
    D = np.array(mono_r.camera.dist)
    out: list[tuple[PatternDetection, PatternDetection]] = []
    renumbered: list[str] = []
    for (dl, dr), rel in zip(candidates, rels, strict=True):
        best_angle = (ref_inv @ rel).rotation_angle()
        best_points = None
        if best_angle > tol and dr.points is not None:
            inv_l = pose_l[dl.name].inverse()
            for perm in grid_symmetries(board.pattern)[1:]:
                pts = np.ascontiguousarray(np.asarray(dr.points)[perm])
                ok, rvec, tvec = cv2.solvePnP(obj, pts, K, D, flags=cv2.SOLVEPNP_IPPE)
                if not ok:
                    continue
                pose = RigidTransform(cv2.Rodrigues(rvec)[0], np.ravel(tvec))
                angle = (ref_inv @ (pose @ inv_l)).rotation_angle()
                if angle < best_angle:
                    best_angle, best_points = angle, pts
        if best_points is not None:
            dr = dataclasses.replace(dr, points=best_points)
            renumbered.append(dr.name)
        out.append((dl, dr))
    return out, tuple(renumbered)


def calibrate_stereo_detections(
    left: Sequence[PatternDetection],
    right: Sequence[PatternDetection],
    board: CalibrationBoard,
    *,
    flags: str | Sequence[str] | None = (),
    reject_factor: float | None = 3.0,
    max_rms: float | None = None,
    min_views: int = 3,
    refine_intrinsics: bool = False,
    strict: bool = False,
) -> StereoCalibrationResult:
    """Calibrate a stereo rig from paired board detections (see :func:`calibrate_stereo`).

    Args:
        left, right: one PatternDetection per image, ``left[i]`` and ``right[i]`` taken at
            the same board pose.
        board: the board.
        flags, reject_factor, max_rms, min_views, refine_intrinsics, strict: see
            :func:`calibrate_stereo`.

    Raises:
        ValidationError: lists of different lengths, cameras of different image sizes, odd
            image sizes with ``strict``, bad options.
        TooFewPointsError: fewer than ``min_views`` pairs with the board in both images.
        DegenerateGeometryError: OpenCV failed or the result is impossible.
    """
    for name in parse_calibration_flags(flags, stereo=True):
        if name in ("use-intrinsic-guess", "fix-focal-length"):
            raise ValidationError(
                f"flag {name!r} is not available in stereo calibration: the start values come "
                "from each camera's own calibration (see refine_intrinsics)"
            )
    names = _check_options(flags, None, reject_factor, max_rms, min_views, stereo=True)
    if "same-focal-length" in names and not refine_intrinsics:
        raise ValidationError(
            "flag 'same-focal-length' acts only when the intrinsics are refined "
            "(refine_intrinsics / --refine-intrinsics)"
        )
    lefts, rights = list(left), list(right)
    if len(lefts) != len(rights):
        raise ValidationError(
            f"stereo calibration needs as many left as right images, got {len(lefts)} left "
            f"and {len(rights)} right"
        )
    if not lefts:
        raise ValidationError("no stereo image pairs given")
    lefts, rights, size, skipped = drop_odd_pairs(lefts, rights, strict)
    mono_flags = tuple(f for f in names if f != "same-focal-length")
    mono_l, mono_r = (
        calibrate_detections(
            dets,
            board,
            flags=mono_flags,
            reject_factor=reject_factor,
            max_rms=max_rms,
            min_views=min_views,
            label=f"{side} camera: ",
            strict=strict,
        )
        for dets, side in ((lefts, "left"), (rights, "right"))
    )
    rejected: list[RejectedView] = []
    bad_l = {r.name: r.reason for r in mono_l.rejected}
    bad_r = {r.name: r.reason for r in mono_r.rejected}
    candidates: list[_Pair] = []
    for dl, dr in zip(lefts, rights, strict=True):
        why = [f"left: {bad_l[dl.name]}"] if dl.name in bad_l else []
        why += [f"right: {bad_r[dr.name]}"] if dr.name in bad_r else []
        if why:
            rejected.append(RejectedView(f"{dl.name} | {dr.name}", "; ".join(why)))
        else:
            candidates.append((dl, dr))
    candidates, renumbered = _align_numbering(candidates, mono_l, mono_r, board)
    value = flags_value(names)
    value |= cv2.CALIB_USE_INTRINSIC_GUESS if refine_intrinsics else cv2.CALIB_FIX_INTRINSIC
    if not refine_intrinsics:
        value &= ~cv2.CALIB_FIX_ASPECT_RATIO & ~cv2.CALIB_FIX_PRINCIPAL_POINT
    obj = np.asarray(board.object_points())

    def fit_pairs(kept: list[_Pair]) -> _StereoFit:
        points_l = [np.asarray(dl.points) for dl, _ in kept]
        points_r = [np.asarray(dr.points) for _, dr in kept]
        return _stereo_fit(obj, points_l, points_r, mono_l.camera, mono_r.camera, size, value)

    def too_few(kept: list[_Pair], dropped: list[RejectedView]) -> TooFewPointsError:
        return TooFewPointsError(
            f"only {len(kept)} usable stereo pair(s) of {len(lefts) + len(skipped)}; stereo "
            f"calibration needs at least {min_views}"
            + rejected_listing([*rejected, *dropped, *skipped])
        )

    with status(f"stereo calibration (R, T) from {len(candidates)} pairs"):
        fit, candidates, dropped = fit_rejecting_worst(
            candidates,
            fit_pairs,
            lambda f: f.per_pair[:, 2],
            name=lambda pair: f"{pair[0].name} | {pair[1].name}",
            reject_factor=reject_factor,
            max_rms=max_rms,
            min_views=min_views,
            too_few=too_few,
        )
    rejected += dropped
    mono_rms = max(mono_l.rms, mono_r.rms)
    if fit.rms > _MAX_RMS_RATIO * mono_rms:
        raise DegenerateGeometryError(
            f"stereo RMS {fit.rms:.3f} px is {fit.rms / mono_rms:.1f} x the single-camera RMS "
            f"({mono_rms:.3f} px): the pairs do not fit one rig. Check that left[i] and "
            "right[i] were taken at the same moment and the lists are in the same order"
            + ("; try without refine_intrinsics" if refine_intrinsics else "")
        )
    for cam, side in ((fit.left, "left"), (fit.right, "right")):
        if not (0.0 <= cam.cx <= size[0] and 0.0 <= cam.cy <= size[1]):
            raise DegenerateGeometryError(
                f"stereo calibration moved the {side} principal point to ({cam.cx:.1f}, "
                f"{cam.cy:.1f}) px, outside the image; try without refine_intrinsics"
            )
    rvec_lr = cv2.Rodrigues(fit.R)[0].ravel()
    _, J = stereo_jacobian(obj, fit.rvecs, fit.tvecs, rvec_lr, fit.T, fit.left, fit.right)
    v = fit.residuals.reshape(-1)
    dof = v.size - J.shape[1]
    sigma0 = float(np.sqrt(v @ v / dof)) if dof > 0 else math.nan
    try:
        N_inv = np.linalg.inv(J.T @ J)
    except np.linalg.LinAlgError:
        raise DegenerateGeometryError(
            "the stereo normal equations are singular: the pairs do not determine R and T"
        ) from None
    cov = sigma0**2 * N_inv[:6, :6]
    pairs = tuple(
        StereoPairView(
            left_name=dl.name,
            right_name=dr.name,
            rms_left=float(fit.per_pair[i, 0]),
            rms_right=float(fit.per_pair[i, 1]),
            rms=float(fit.per_pair[i, 2]),
            pose=RigidTransform(cv2.Rodrigues(fit.rvecs[i])[0], fit.tvecs[i]),
            residuals_left=fit.residuals[i, 0],
            residuals_right=fit.residuals[i, 1],
            points_left=dl.points,
            points_right=dr.points,
        )
        for i, (dl, dr) in enumerate(candidates)
    )
    return StereoCalibrationResult(
        left_camera=fit.left,
        right_camera=fit.right,
        R=fit.R,
        T=fit.T,
        E=fit.E,
        F=fit.F,
        rms=fit.rms,
        pairs=pairs,
        rejected=tuple(rejected),
        left=mono_l,
        right=mono_r,
        covariance=cov,
        sigma0=sigma0,
        refine_intrinsics=bool(refine_intrinsics),
        flags=names,
        renumbered=renumbered,
        skipped=skipped,
    )


_MAX_RMS_RATIO = 4.0
"""A stereo RMS above this multiple of the worse single-camera RMS means the pairs do not
fit one rig (lists out of order, a camera moved): an error, not a result."""


def _names(items: Sequence[Any], side: str) -> list[str] | None:
    """File names for paths (None: detect_patterns' default), ``left<i>`` for arrays."""
    if all(isinstance(item, str | os.PathLike) for item in items):
        return None
    return [
        Path(item).name if isinstance(item, str | os.PathLike) else f"{side}{i}"
        for i, item in enumerate(items)
    ]


def calibrate_stereo(
    left: Sequence[Any],
    right: Sequence[Any],
    *,
    pattern: Any = (9, 6),
    square: float = 0.025,
    board: str = "chessboard",
    flags: str | Sequence[str] | None = (),
    reject_factor: float | None = 3.0,
    max_rms: float | None = None,
    min_views: int = 3,
    refine_intrinsics: bool = False,
    detector: str = "auto",
    subpix_window: int | None = None,
    strict: bool = False,
) -> StereoCalibrationResult:
    """Calibrate a stereo rig from pairs of board images.

    Args:
        left, right: image files or (h, w[, 3]) uint8 arrays; ``left[i]`` and ``right[i]``
            show the same board pose. All images of one size; a pair with an image of
            another size than most is dropped with a warning (see ``strict``).
        pattern: (cols, rows) or ``"9x6"``: chessboard inner corners or grid circles.
        square: square side or circle spacing, metres (T and the baseline come out in it).
        board: ``"chessboard"``, ``"circles"`` or ``"acircles"``.
        flags: OpenCV flags by name for the single-camera calibrations (see
            :data:`meshwright.calib.mono.CALIBRATION_FLAGS`), plus ``same-focal-length``
            (with ``refine_intrinsics``).
        reject_factor: reject views and pairs whose RMS exceeds this multiple of the median
            (None: never).
        max_rms: reject views and pairs whose RMS exceeds this many px.
        min_views: fewest usable views per camera and pairs (>= 3).
        refine_intrinsics: let stereoCalibrate refine the intrinsics from the single-camera
            values (default: keep them fixed, OpenCV's recommendation).
        detector, subpix_window: see :func:`meshwright.calib.board.detect_pattern`.
        strict: refuse images of odd sizes (ValidationError) instead of dropping their pairs.

    Returns:
        StereoCalibrationResult: left / right cameras (left = world), R, T (metres), E, F,
        baseline in metres and squares with its standard deviation, per-pair RMS, rejected
        pairs with reasons, and both single-camera results.

    Raises:
        FormatError: an image file is missing or unreadable (naming it).
        TooFewPointsError: the board found in no image of a camera (naming them), or too few
            usable views or pairs.
        ValidationError: bad pattern, flags or options; different list lengths or sizes.
        DegenerateGeometryError: OpenCV failed or the views do not determine the rig.
    """
    spec = CalibrationBoard(pattern, square, board)
    _check_options(flags, None, reject_factor, max_rms, min_views, stereo=True)
    left_items, right_items = list(left), list(right)
    if len(left_items) != len(right_items):
        raise ValidationError(
            f"stereo calibration needs as many left as right images, got {len(left_items)} "
            f"left and {len(right_items)} right"
        )
    det_l, det_r = (
        detect_patterns(
            items,
            spec,
            names=_names(items, side),
            detector=detector,
            subpix_window=subpix_window,
            description=f"finding the board in the {side} images",
        )
        for items, side in ((left_items, "left"), (right_items, "right"))
    )
    return calibrate_stereo_detections(
        det_l,
        det_r,
        spec,
        flags=flags,
        reject_factor=reject_factor,
        max_rms=max_rms,
        min_views=min_views,
        refine_intrinsics=refine_intrinsics,
        strict=strict,
    )
