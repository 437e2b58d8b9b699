"""Single-camera calibration from board views (Zhang's method, seed 003), with OpenCV.

``cv2.calibrateCameraExtended`` does the estimation: Zhang's closed-form start from the
board homographies, then Levenberg-Marquardt on the reprojection error of all views, for the
intrinsics (fx, fy, cx, cy), the 5-coefficient Brown distortion (k1, k2, p1, p2, k3, the model
of :class:`meshwright.core.Camera`) and one board pose per view. It also returns the parameter
standard deviations (sigma0 * sqrt(diag((J^T J)^-1)), sigma0^2 = residual sum of squares /
(observations - parameters)) and the per-view RMS.

What is ours (OpenCV leaves it to the caller):

- Images whose size differs from that of most images (a stray photo among the board views)
  are skipped with a warning naming them, or refused with ``strict``; they are listed in the
  result's ``skipped``.
- Bad views are rejected automatically, each with its reason: the board was not found, or the
  view's RMS exceeds ``reject_factor`` x the median per-view RMS or an absolute ``max_rms``.
  The worst offending view is dropped and the camera recalibrated, one view at a time, until no
  view offends; fewer than ``min_views`` usable views is an error. These rules live in
  :mod:`meshwright.calib.selection`, shared with the stereo calibration.
- Residuals and per-view RMS are recomputed with :meth:`Camera.project` (the same model), so
  the result's numbers are the ones the rest of meshwright will see.
- The OpenCV flags are named (``fix-aspect-ratio``, ``zero-tangent``, ...); the flags of
  distortion models that ``Camera`` cannot hold (rational, thin prism, tilted) are refused.
- How much of the image the board covered: the share of the cells of an 8 x 6 grid over the
  image that hold a detected corner (:func:`coverage_grid`); distortion is only determined
  where the board was.
- With ``fix-aspect-ratio`` OpenCV estimates fy only and reports sigma_fx = 0; since
  fx = a fy with the fixed ratio a, sigma_fx = a sigma_fy is reported instead.

References: Z. Zhang, "A flexible new technique for camera calibration", IEEE TPAMI 22(11),
2000, doi:10.1109/34.888718 (seed 003, ref. [1]).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from meshwright.calib.board import CalibrationBoard, PatternDetection, detect_patterns
from meshwright.calib.selection import (
    RejectedView,
    drop_odd_sizes,
    fit_rejecting_worst,
    not_found_error,
    rejected_listing,
)
from meshwright.core.camera import DISTORTION_NAMES, Camera
from meshwright.core.checks import check_positive, frozen
from meshwright.core.errors import DegenerateGeometryError, TooFewPointsError, ValidationError
from meshwright.core.progress import status
from meshwright.core.transform import RigidTransform
from meshwright.report.metrics import quantity

CALIBRATION_FLAGS: Mapping[str, int] = {
    "fix-aspect-ratio": cv2.CALIB_FIX_ASPECT_RATIO,
    "fix-principal-point": cv2.CALIB_FIX_PRINCIPAL_POINT,
    "fix-focal-length": cv2.CALIB_FIX_FOCAL_LENGTH,
    "zero-tangent": cv2.CALIB_ZERO_TANGENT_DIST,
    "fix-tangent": cv2.CALIB_FIX_TANGENT_DIST,
    "fix-k1": cv2.CALIB_FIX_K1,
    "fix-k2": cv2.CALIB_FIX_K2,
    "fix-k3": cv2.CALIB_FIX_K3,
    "use-intrinsic-guess": cv2.CALIB_USE_INTRINSIC_GUESS,
}
"""Named OpenCV calibration flags (``cv2.CALIB_*``) accepted by :func:`calibrate_camera`."""

STEREO_ONLY_FLAGS: Mapping[str, int] = {"same-focal-length": cv2.CALIB_SAME_FOCAL_LENGTH}
"""Flags that only :func:`meshwright.calib.stereo.calibrate_stereo` accepts."""

UNSUPPORTED_FLAGS = (
    "rational-model",
    "thin-prism-model",
    "tilted-model",
    "fix-k4",
    "fix-k5",
    "fix-k6",
    "fix-s1-s2-s3-s4",
    "fix-taux-tauy",
)
"""OpenCV flags of distortion models beyond Brown's 5 coefficients: refused."""

INTRINSIC_NAMES = ("fx", "fy", "cx", "cy", *DISTORTION_NAMES)
"""Names of the estimated intrinsic parameters, in OpenCV's order."""

COVERAGE_GRID = (8, 6)
"""(columns, rows) of the grid over the image whose cells :func:`coverage_grid` marks."""

_FIXED_BY_FLAG = {
    "fix-principal-point": ("cx", "cy"),
    "fix-focal-length": ("fx", "fy"),
    "zero-tangent": ("p1", "p2"),
    "fix-tangent": ("p1", "p2"),
    "fix-k1": ("k1",),
    "fix-k2": ("k2",),
    "fix-k3": ("k3",),
}


def _normalise_flag(name: str) -> str:
    text = str(name).strip().lower().replace("_", "-")
    return text.removeprefix("calib-")


def parse_calibration_flags(
    flags: str | Sequence[str] | None, *, stereo: bool = False
) -> tuple[str, ...]:
    """Normalise flag names: a comma-separated string or a sequence of names.

    Names are case-insensitive; ``_`` and ``-`` are alike; OpenCV's ``CALIB_`` prefix may be
    given (``CALIB_FIX_ASPECT_RATIO`` == ``fix-aspect-ratio``).

    Returns:
        the canonical names, each once, in the order given.

    Raises:
        ValidationError: an unknown name (listing the known ones), or a distortion model that
            :class:`~meshwright.core.Camera` cannot hold (``rational-model``, ...).

    Example:
        >>> parse_calibration_flags("fix-aspect-ratio, ZERO_TANGENT")
        ('fix-aspect-ratio', 'zero-tangent')
    """
    if flags is None:
        return ()
    raw = flags.split(",") if isinstance(flags, str) else list(flags)
    known = dict(CALIBRATION_FLAGS)
    if stereo:
        known.update(STEREO_ONLY_FLAGS)
    out: list[str] = []
    for item in raw:
        if not isinstance(item, str):
            raise ValidationError(f"`flags` must be names (strings), got {item!r}")
        name = _normalise_flag(item)
        if not name:
            continue
        if name in UNSUPPORTED_FLAGS:
            raise ValidationError(
                f"flag {item!r} is not supported: meshwright's Camera holds the 5-coefficient "
                "Brown distortion model (k1, k2, p1, p2, k3) only"
            )
        if name not in known:
            extra = "" if stereo or name not in STEREO_ONLY_FLAGS else " (stereo calibration only)"
            raise ValidationError(
                f"unknown calibration flag {item!r}{extra}; known flags: {', '.join(known)}"
            )
        if name not in out:
            out.append(name)
    return tuple(out)


def flags_value(names: Sequence[str]) -> int:
    """OR of the ``cv2.CALIB_*`` values of canonical flag names."""
    table = {**CALIBRATION_FLAGS, **STEREO_ONLY_FLAGS}
    value = 0
    for name in names:
        value |= table[name]
    return value


@dataclass(frozen=True, eq=False)
class CalibrationView:
    """One view used in a calibration.

    Attributes:
        name: image name.
        rms: reprojection RMS of the view, px (sqrt of the mean squared point distance).
        pose: board to camera, ``x_c = R x_b + t`` (t in the board's unit, metres).
        rotation_std: (3,) float64 standard deviations of the pose's rotation vector, rad.
        translation_std: (3,) float64 standard deviations of ``pose.t``, metres.
        image_points: (n, 2) float64 detected points, px.
        residuals: (n, 2) float64 projected minus detected points, px.
    """

    name: str
    rms: float
    pose: RigidTransform
    rotation_std: np.ndarray
    translation_std: np.ndarray
    image_points: np.ndarray
    residuals: np.ndarray

    def __post_init__(self) -> None:
        for attr in ("rotation_std", "translation_std", "image_points", "residuals"):
            object.__setattr__(self, attr, frozen(np.asarray(getattr(self, attr), np.float64)))

    @property
    def max_error(self) -> float:
        """Largest residual length of the view, px."""
        return float(np.max(np.linalg.norm(self.residuals, axis=1)))


@dataclass(frozen=True, eq=False)
class CalibrationResult:
    """A calibrated camera and its precision.

    Attributes:
        camera: intrinsics, distortion and image size (identity pose).
        rms: reprojection RMS over all points of all used views, px.
        views: the used views, in input order.
        rejected: the views left out, with their reasons, in order of rejection.
        std: standard deviations of fx, fy, cx, cy (px) and k1, k2, p1, p2, k3 (unitless);
            0.0 for a parameter held fixed.
        board: the board.
        flags: the canonical OpenCV flag names used.
        sigma0: a-posteriori standard deviation of one image coordinate, px
            (sqrt(v'v / (observations - parameters))).
        n_parameters: number of estimated parameters (intrinsics + 6 per view).
        skipped: images left out before calibrating because their size differs from that
            of most images (reason names both sizes).
    """

    camera: Camera
    rms: float
    views: tuple[CalibrationView, ...]
    rejected: tuple[RejectedView, ...]
    std: Mapping[str, float]
    board: CalibrationBoard
    flags: tuple[str, ...]
    sigma0: float
    n_parameters: int
    skipped: tuple[RejectedView, ...] = ()

    @property
    def per_view_rms(self) -> np.ndarray:
        """(n_views,) float64 RMS of each used view, px."""
        return np.array([v.rms for v in self.views], dtype=np.float64)

    @property
    def used(self) -> tuple[str, ...]:
        """Names of the used views."""
        return tuple(v.name for v in self.views)

    @property
    def poses(self) -> tuple[RigidTransform, ...]:
        """Board-to-camera transforms of the used views."""
        return tuple(v.pose for v in self.views)

    @property
    def fixed(self) -> tuple[str, ...]:
        """Intrinsic parameters held fixed by the flags."""
        names: list[str] = []
        for flag in self.flags:
            for p in _FIXED_BY_FLAG.get(flag, ()):
                if p not in names:
                    names.append(p)
        return tuple(n for n in INTRINSIC_NAMES if n in names)

    @property
    def coverage(self) -> np.ndarray:
        """(rows, cols) bool cells of :data:`COVERAGE_GRID` holding a corner of a used view."""
        cam = self.camera
        return coverage_grid([v.image_points for v in self.views], (cam.width, cam.height))

    def metrics(self) -> dict[str, Any]:
        """The calibration's numbers for ``metrics.json`` (quantities with units)."""
        cam = self.camera
        intr = {"fx": cam.fx, "fy": cam.fy, "cx": cam.cx, "cy": cam.cy}
        return {
            "board": {
                "kind": self.board.kind,
                "pattern": f"{self.board.pattern[0]}x{self.board.pattern[1]}",
                "square": quantity(self.board.square, "m"),
            },
            "flags": list(self.flags),
            "image_size": [cam.width, cam.height],
            "rms": quantity(self.rms, "px"),
            "sigma0": quantity(self.sigma0, "px"),
            "n_views": {
                "used": len(self.views),
                "rejected": len(self.rejected),
                "skipped": len(self.skipped),
                "total": len(self.views) + len(self.rejected) + len(self.skipped),
            },
            "coverage": {
                "share": float(self.coverage.mean()),
                "grid": f"{COVERAGE_GRID[0]}x{COVERAGE_GRID[1]}",
            },
            "intrinsics": {k: quantity(v, "px") for k, v in intr.items()},
            "distortion": dict(zip(DISTORTION_NAMES, cam.dist.tolist(), strict=True)),
            "std": {k: quantity(v, "px") if k in intr else v for k, v in self.std.items()},
            "fixed": list(self.fixed),
            "views": [
                {
                    "name": v.name,
                    "rms": quantity(v.rms, "px"),
                    "max_error": quantity(v.max_error, "px"),
                    "distance": quantity(float(np.linalg.norm(v.pose.t)), "m"),
                }
                for v in self.views
            ],
            "rejected": [
                {"name": r.name, "reason": r.reason, "rms": quantity(r.rms, "px")}
                for r in self.rejected
            ],
            "skipped": [{"name": r.name, "reason": r.reason} for r in self.skipped],
        }

    def summary(self, *, worst: int = 3) -> str:
        """A few lines for the terminal: intrinsics, RMS, worst and rejected views."""
        cam = self.camera
        s = self.std
        lines = [
            f"camera {cam.width}x{cam.height}: fx={cam.fx:.3f}±{s['fx']:.3f} "
            f"fy={cam.fy:.3f}±{s['fy']:.3f} cx={cam.cx:.3f}±{s['cx']:.3f} "
            f"cy={cam.cy:.3f}±{s['cy']:.3f} px",
            "distortion: "
            + " ".join(f"{n}={v:.5g}" for n, v in zip(DISTORTION_NAMES, cam.dist, strict=True)),
            f"RMS {self.rms:.4f} px over {len(self.views)} views "
            f"({len(self.rejected)} rejected"
            + (f", {len(self.skipped)} skipped" if self.skipped else "")
            + f"), sigma0 {self.sigma0:.4f} px",
            f"board coverage {self.coverage.mean():.0%} of the image "
            f"({COVERAGE_GRID[0]}x{COVERAGE_GRID[1]} cells)",
        ]
        order = np.argsort(-self.per_view_rms)[:worst]
        lines.append(
            "worst views: "
            + ", ".join(f"{self.views[i].name} {self.views[i].rms:.3f} px" for i in order)
        )
        lines.extend(f"rejected {r.name}: {r.reason}" for r in self.rejected)
        lines.extend(f"skipped {r.name}: {r.reason}" for r in self.skipped)
        return "\n".join(lines)


def coverage_grid(
    points: Sequence[np.ndarray], image_size: tuple[int, int], grid: tuple[int, int] = COVERAGE_GRID
) -> np.ndarray:
    """Which cells of a ``grid`` (cols, rows) over the image hold at least one of ``points``.

    Args:
        points: (n, 2) pixel positions per view.
        image_size: (width, height) px.
        grid: (columns, rows) of equal cells.

    Returns:
        (rows, cols) bool; its mean is the share of the image the board reached.
    """
    cols, rows = grid
    w, h = image_size
    out = np.zeros((rows, cols), dtype=bool)
    for pts in points:
        p = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
        p = p[np.all(np.isfinite(p), axis=1)]
        i = np.clip(np.floor(p[:, 0] / w * cols), 0, cols - 1).astype(np.int64)
        j = np.clip(np.floor(p[:, 1] / h * rows), 0, rows - 1).astype(np.int64)
        out[j, i] = True
    return out


@dataclass(frozen=True, eq=False)
class _Fit:
    """One run of calibrateCameraExtended on a set of views."""

    camera: Camera
    rvecs: np.ndarray  # (n, 3)
    tvecs: np.ndarray  # (n, 3)
    std_intrinsics: np.ndarray  # (9,)
    std_extrinsics: np.ndarray  # (n, 6)
    residuals: tuple[np.ndarray, ...]
    per_view_rms: np.ndarray
    rms: float
    sigma0: float
    n_parameters: int


def _n_free_intrinsics(flags: Sequence[str]) -> int:
    fixed: set[str] = set()
    for flag in flags:
        fixed.update(_FIXED_BY_FLAG.get(flag, ()))
    free = len(INTRINSIC_NAMES) - len(fixed)
    if "fix-aspect-ratio" in flags and "fix-focal-length" not in flags:
        free -= 1
    return free


def _fit_camera(
    object_points: Sequence[np.ndarray],
    image_points: Sequence[np.ndarray],
    image_size: tuple[int, int],
    *,
    flags: Sequence[str] = (),
    initial: Camera | None = None,
    label: str = "",
) -> _Fit:
    """One calibrateCameraExtended run (no rejection); see :func:`calibrate_detections`."""
    w, h = image_size
    value = flags_value(flags)
    if initial is not None:
        K0 = np.array(initial.K, dtype=np.float64)
        D0 = np.array(initial.dist, dtype=np.float64).reshape(5, 1)
    else:
        K0 = np.eye(3)
        D0 = np.zeros((5, 1))
    objs = [np.ascontiguousarray(o, dtype=np.float64).reshape(-1, 1, 3) for o in object_points]
    imgs = [np.ascontiguousarray(p, dtype=np.float64).reshape(-1, 1, 2) for p in image_points]
    try:
        _, K, D, rvecs, tvecs, std_in, std_ex, _ = cv2.calibrateCameraExtended(
            objs, imgs, (int(w), int(h)), K0, D0, flags=value
        )
    except cv2.error as exc:
        msg = str(exc).strip().splitlines()[-1] if str(exc).strip() else "unknown error"
        raise DegenerateGeometryError(
            f"{label}camera calibration failed in OpenCV ({msg}); the views may be too few or "
            "too alike (tilt the board in different directions)"
        ) from None
    K = np.asarray(K, dtype=np.float64)
    D = np.asarray(D, dtype=np.float64).ravel()
    if D.size > 5 and np.any(D[5:]):  # pragma: no cover - only with the refused model flags
        raise DegenerateGeometryError(f"{label}OpenCV returned {D.size} distortion coefficients")
    if not (np.all(np.isfinite(K)) and np.all(np.isfinite(D[:5]))):
        raise DegenerateGeometryError(f"{label}camera calibration diverged (non-finite result)")
    if K[0, 0] <= 0 or K[1, 1] <= 0:
        raise DegenerateGeometryError(
            f"{label}camera calibration gave focal lengths fx={K[0, 0]:.4g}, fy={K[1, 1]:.4g} px"
        )
    if not (0.0 <= K[0, 2] <= w and 0.0 <= K[1, 2] <= h):
        raise DegenerateGeometryError(
            f"{label}camera calibration put the principal point at ({K[0, 2]:.1f}, "
            f"{K[1, 2]:.1f}) px, outside the {w}x{h} image: the views do not constrain the "
            "camera (use more, differently tilted views, or fix-principal-point)"
        )
    K[1, 0] = K[2, 0] = K[2, 1] = 0.0
    K[2, 2] = 1.0
    camera = Camera(int(w), int(h), K, D[:5], name=initial.name if initial else "camera")
    rv = np.asarray(rvecs, dtype=np.float64).reshape(-1, 3)
    tv = np.asarray(tvecs, dtype=np.float64).reshape(-1, 3)
    residuals = []
    for o, p, r, t in zip(object_points, image_points, rv, tv, strict=True):
        pose_cam = camera.replace(R=cv2.Rodrigues(r)[0], t=t)
        residuals.append(pose_cam.project(np.asarray(o, np.float64)) - np.asarray(p, np.float64))
    sq = np.array([np.sum(r * r) for r in residuals])
    counts = np.array([len(r) for r in residuals])
    if not np.all(np.isfinite(sq)):
        raise DegenerateGeometryError(
            f"{label}a board pose lies behind the camera after calibration (non-finite "
            "reprojection); check the views"
        )
    per_view = np.sqrt(sq / counts)
    rms = float(np.sqrt(sq.sum() / counts.sum()))
    n_par = _n_free_intrinsics(flags) + 6 * len(residuals)
    dof = 2 * int(counts.sum()) - n_par
    sigma0 = float(np.sqrt(sq.sum() / dof)) if dof > 0 else math.nan
    std_in = np.asarray(std_in, dtype=np.float64).ravel()[:9].copy()
    if "fix-aspect-ratio" in flags and std_in[0] == 0.0 and "fix-focal-length" not in flags:
        std_in[0] = K[0, 0] / K[1, 1] * std_in[1]
    return _Fit(
        camera=camera,
        rvecs=rv,
        tvecs=tv,
        std_intrinsics=std_in,
        std_extrinsics=np.asarray(std_ex, dtype=np.float64).reshape(-1, 6),
        residuals=tuple(residuals),
        per_view_rms=per_view,
        rms=rms,
        sigma0=sigma0,
        n_parameters=n_par,
    )


def _check_options(
    flags: str | Sequence[str] | None,
    initial: Camera | None,
    reject_factor: float | None,
    max_rms: float | None,
    min_views: int,
    *,
    stereo: bool = False,
) -> tuple[str, ...]:
    names = list(parse_calibration_flags(flags, stereo=stereo))
    if initial is not None:
        if not isinstance(initial, Camera):
            raise ValidationError(f"`initial` must be a Camera, got {type(initial).__name__}")
        if "use-intrinsic-guess" not in names:
            names.append("use-intrinsic-guess")
    elif "use-intrinsic-guess" in names:
        raise ValidationError("flag 'use-intrinsic-guess' needs an `initial` camera to start from")
    if "fix-focal-length" in names and initial is None:
        raise ValidationError(
            "flag 'fix-focal-length' needs an `initial` camera (the focal length)"
        )
    if reject_factor is not None:
        reject_factor = check_positive(reject_factor, "reject_factor")
        if reject_factor <= 1.0:
            raise ValidationError(
                f"`reject_factor` must be > 1 (a multiple of the median view RMS), got "
                f"{reject_factor!r}"
            )
    if max_rms is not None:
        check_positive(max_rms, "max_rms")
    if isinstance(min_views, bool) or not isinstance(min_views, int) or min_views < 3:
        raise ValidationError(f"`min_views` must be an integer >= 3, got {min_views!r}")
    return tuple(names)


def calibrate_detections(
    detections: Sequence[PatternDetection],
    board: CalibrationBoard,
    *,
    flags: str | Sequence[str] | None = (),
    reject_factor: float | None = 3.0,
    max_rms: float | None = None,
    min_views: int = 3,
    initial: Camera | None = None,
    label: str = "",
    strict: bool = False,
) -> CalibrationResult:
    """Calibrate a camera from board detections (see :func:`calibrate_camera`).

    Args:
        detections: one PatternDetection per image (found or not), e.g. from
            :func:`meshwright.calib.board.detect_patterns`.
        board: the board they were found with.
        flags, reject_factor, max_rms, min_views, initial, strict: see
            :func:`calibrate_camera`.
        label: prefix of error messages (``"left camera: "``).

    Raises:
        TooFewPointsError: the board found in no image (naming them), or fewer than
            ``min_views`` usable views (naming the rejected ones and why).
        DegenerateGeometryError: OpenCV failed or gave an impossible camera.
        ValidationError: bad options, images of odd sizes with ``strict``.
    """
    names = _check_options(flags, initial, reject_factor, max_rms, min_views)
    dets = list(detections)
    if not dets:
        raise ValidationError(f"{label}no detections given")
    for d in dets:
        if not isinstance(d, PatternDetection):
            raise ValidationError(
                f"`detections` must hold PatternDetection objects, got {type(d).__name__}"
            )
        if d.points is not None and len(d.points) != board.n_points:
            raise ValidationError(
                f"{label}{d.name}: {len(d.points)} points for a board of {board.n_points}"
            )
    dets, size, skipped = drop_odd_sizes(dets, strict=strict, label=label)
    if initial is not None and (initial.width, initial.height) != size:
        raise ValidationError(
            f"{label}`initial` camera is {initial.width}x{initial.height}, the images are "
            f"{size[0]}x{size[1]}"
        )
    rejected = [RejectedView(d.name, d.reason or "board not found") for d in dets if not d.found]
    used = [d for d in dets if d.found]
    if not used:
        raise not_found_error(dets, board, label)
    obj = np.asarray(board.object_points())

    def fit_views(views: list[PatternDetection]) -> _Fit:
        points = [d.points for d in views if d.points is not None]
        return _fit_camera(
            [obj] * len(views), points, size, flags=names, initial=initial, label=label
        )

    def too_few(kept: list[PatternDetection], dropped: list[RejectedView]) -> TooFewPointsError:
        return TooFewPointsError(
            f"{label}only {len(kept)} usable view(s) of {len(dets) + len(skipped)} "
            f"({', '.join(d.name for d in kept) or 'none'}); calibration needs at least "
            f"{min_views}" + rejected_listing([*rejected, *dropped, *skipped])
        )

    with status(f"{label}calibrating the camera (Zhang's method) from {len(used)} views"):
        fit, used, dropped = fit_rejecting_worst(
            used,
            fit_views,
            lambda f: f.per_view_rms,
            name=lambda d: d.name,
            reject_factor=reject_factor,
            max_rms=max_rms,
            min_views=min_views,
            too_few=too_few,
        )
    rejected += dropped
    views = tuple(
        CalibrationView(
            name=d.name,
            rms=float(fit.per_view_rms[i]),
            pose=RigidTransform(cv2.Rodrigues(fit.rvecs[i])[0], fit.tvecs[i]),
            rotation_std=fit.std_extrinsics[i, :3],
            translation_std=fit.std_extrinsics[i, 3:],
            image_points=np.asarray(d.points),
            residuals=fit.residuals[i],
        )
        for i, d in enumerate(used)
    )
    std = dict(zip(INTRINSIC_NAMES, (float(x) for x in fit.std_intrinsics), strict=True))
    return CalibrationResult(
        camera=fit.camera,
        rms=fit.rms,
        views=views,
        rejected=tuple(rejected),
        std=std,
        board=board,
        flags=names,
        sigma0=fit.sigma0,
        n_parameters=fit.n_parameters,
        skipped=skipped,
    )


def calibrate_camera(
    images_or_paths: Sequence[Any],
    *,
    pattern: Any = (9, 6),
    square: float = 0.025,
    board: str = "chessboard",
    flags: str | Sequence[str] | None = (),
    reject_factor: float | None = 3.0,
    max_rms: float | None = None,
    min_views: int = 3,
    initial: Camera | None = None,
    detector: str = "auto",
    subpix_window: int | None = None,
    names: Sequence[str] | None = None,
    strict: bool = False,
) -> CalibrationResult:
    """Calibrate one camera from images of a chessboard or circle grid.

    Args:
        images_or_paths: image files (str / PathLike) or (h, w[, 3]) uint8 arrays, of one
            size; images of another size than most are skipped with a warning (see
            ``strict``).
        pattern: (cols, rows) or ``"9x6"``: inner corners of a chessboard (a board of 10 x 7
            squares is 9x6), or circles per row and column of a grid.
        square: square side or circle spacing, metres (the poses come out in this unit).
        board: ``"chessboard"``, ``"circles"`` (symmetric grid) or ``"acircles"``.
        flags: OpenCV flags by name, a comma-separated string or a sequence; see
            :data:`CALIBRATION_FLAGS`. ``rational-model`` and the other models beyond 5
            coefficients are refused.
        reject_factor: reject a view whose RMS exceeds this multiple of the median view RMS
            (None: never).
        max_rms: reject a view whose RMS exceeds this many px (None: no absolute limit).
        min_views: fewest usable views (>= 3).
        initial: start values of K and distortion (sets ``use-intrinsic-guess``); needed by
            ``fix-focal-length``.
        detector: chessboard detector, ``auto`` (classic, then sb), ``classic`` or ``sb``.
        subpix_window: fixed ``cornerSubPix`` half-window, px; None adapts it to the corner
            spacing (see :mod:`meshwright.calib.board`).
        names: one name per image (default: file names, or ``view<i>``).
        strict: refuse images whose size differs from that of most images
            (ValidationError) instead of skipping them with a warning.

    Returns:
        CalibrationResult: the Camera (K in px, distortion, image size), RMS, per-view RMS and
        poses, parameter standard deviations, rejected views with reasons, skipped images.

    Raises:
        FormatError: an image file is missing or unreadable (naming it).
        TooFewPointsError: the board found in no image (naming them), or fewer than
            ``min_views`` usable views.
        DegenerateGeometryError: the views do not determine the camera.
        ValidationError: a bad pattern (``"9by6"``), flag, board kind or option.

    Example:
        >>> from meshwright.synth import chessboard_views
        >>> views = chessboard_views(n_views=6, seed=3)  # doctest: +SKIP
        >>> calibrate_camera(views.images).camera.fx  # doctest: +SKIP
    """
    spec = CalibrationBoard(pattern, square, board)
    _check_options(flags, initial, reject_factor, max_rms, min_views)
    detections = detect_patterns(
        images_or_paths, spec, names=names, detector=detector, subpix_window=subpix_window
    )
    return calibrate_detections(
        detections,
        spec,
        flags=flags,
        reject_factor=reject_factor,
        max_rms=max_rms,
        min_views=min_views,
        initial=initial,
        strict=strict,
    )
