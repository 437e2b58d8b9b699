"""Laser plane calibration (seed 004): the light plane from images of a board crossed by the line.

For each view the board pose (board to camera, from the board detected in the image and
``cv2.solvePnP`` through the calibrated camera, or given, e.g. the poses of a Zhang
calibration of the same images) fixes the board plane; the stripe centres inside the board
area are back-projected to camera rays (distortion removed) and intersected with that plane,
giving 3D points in the camera frame. One total-least-squares plane (PCA) is fitted to the
points of all views.

Precision: the fit is parametrised about the PCA solution by two tilts ``(a, b)`` of the normal
(along the tangent basis ``u, v``) and the offset ``δ`` at the centroid ``c``; with the Jacobian
``J = [q·u, q·v, -1]`` (``q = x - c``) of the point-to-plane residuals ``r``:

- ``covariance`` (residuals): ``σ0² (JᵀJ)⁻¹`` with ``σ0² = rᵀr / (m - 3)`` (points independent);
- ``covariance_views`` (views as clusters, the sandwich estimate
  ``G/(G-1) (JᵀJ)⁻¹ Σ_v (J_vᵀ r_v)(J_vᵀ r_v)ᵀ (JᵀJ)⁻¹``): also holds what one view's points
  share (its board pose error), which the first ignores; noisy with few views.

Both are mapped to the 4 plane coefficients ``(n, d)`` (``n·x + d = 0``) by
``n = n0 + a u + b v``, ``d = -(n·c + δ)``, i.e. ``C4 = G C3 Gᵀ`` with
``G = [[u, v, 0], [-c·u, -c·v, -1]]`` (rank 3: the normal stays unit to first order).

Robustness: a view whose points disagree with the plane of the others (its RMS distance more
than ``reject`` times the median of the views' RMS) is dropped, worst first, and the plane
refitted; dropped views stay in ``views`` with the reason.

Stripe centres on a printed board: a laser line bright enough to saturate the sensor has a white
core (all channels near 255) on the white board, so a "redness" signal such as
``R - (G + B) / 2`` peaks at the line's two edges, several pixels apart, and a per-column peak
or centroid jumps between them. On the 12 real circle-grid poses of the test data a per-column
redness centroid put the views' points between -2.5 and +0.7 mm (mean) off the published
plane, with median offsets up to 3.4 mm; with the line-free image of each pose subtracted (all
channels, ``background``) the 12 views agree to 0.1 mm (mean offset per view).

Hand-written: the view bookkeeping and the covariance mapping (numpy); detection and PnP are
OpenCV's (via :mod:`meshwright.calib.board`).
"""

from __future__ import annotations

import dataclasses
import importlib
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import cv2
import numpy as np

from meshwright.calib.board import CalibrationBoard, detect_pattern, read_gray_image
from meshwright.core.camera import Camera
from meshwright.core.checks import frozen
from meshwright.core.errors import DegenerateGeometryError, ValidationError
from meshwright.core.transform import RigidTransform


class StripeLike(Protocol):
    """What the plane and triangulation need of ``meshwright.laser.stripe.StripePoints``."""

    @property
    def uv(self) -> np.ndarray: ...

    @property
    def sigma(self) -> np.ndarray: ...


@dataclass(frozen=True)
class ViewResidual:
    """One calibration view.

    Attributes:
        name: image name.
        n_points: stripe points on the board used (0 when the view was unusable).
        rms: RMS distance of its points to the final plane, unit (NaN when unusable).
        mean: mean signed distance (n·x + d) of its points, unit (NaN when unusable).
        used: whether its points are in the final fit.
        reason: why not (None when used).
    """

    name: str
    n_points: int
    rms: float
    mean: float
    used: bool
    reason: str | None = None

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "n_points": self.n_points,
            "rms": None if math.isnan(self.rms) else self.rms,
            "mean": None if math.isnan(self.mean) else self.mean,
            "used": self.used,
            "reason": self.reason,
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> ViewResidual:
        return cls(
            str(d["name"]),
            int(d["n_points"]),
            float("nan") if d.get("rms") is None else float(d["rms"]),
            float("nan") if d.get("mean") is None else float(d["mean"]),
            bool(d["used"]),
            d.get("reason"),
        )


@dataclass(frozen=True, eq=False)
class LaserPlaneFit:
    """A calibrated laser plane ``normal·x + d = 0`` in the camera frame.

    Attributes:
        normal: (3,) float64 unit normal (sign: ``d <= 0``, pointing away from the camera).
        d: offset, the cameras' unit (``-d`` is the plane's distance from the camera centre).
        covariance: (4, 4) float64 covariance of ``(n_x, n_y, n_z, d)`` from the residuals
            (see the module docstring), unit² for d.
        covariance_views: (4, 4) the same with the views as clusters (board pose errors
            included), or None with fewer than 3 views.
        rms: RMS point-to-plane distance of the used points, unit.
        sigma0: ``sqrt(rᵀr / (m - 3))``, unit.
        n_points: points used; n_views: views used.
        views: per-view residuals (used and rejected).
        unit: length unit ('' when unknown).
    """

    normal: np.ndarray
    d: float
    covariance: np.ndarray
    rms: float
    sigma0: float
    n_points: int
    n_views: int
    views: tuple[ViewResidual, ...] = ()
    covariance_views: np.ndarray | None = None
    unit: str = ""
    centroid: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        n = np.asarray(self.normal, dtype=np.float64).reshape(3)
        if not np.all(np.isfinite(n)) or np.linalg.norm(n) == 0:
            raise ValidationError(f"`normal` must be a finite non-zero 3-vector, got {n.tolist()}")
        scale = float(np.linalg.norm(n))
        object.__setattr__(self, "normal", frozen(n / scale))
        object.__setattr__(self, "d", float(self.d) / scale)
        cov = np.asarray(self.covariance, dtype=np.float64)
        if cov.shape != (4, 4):
            raise ValidationError(f"`covariance` must be (4, 4), got shape {cov.shape}")
        object.__setattr__(self, "covariance", frozen(cov))
        if self.covariance_views is not None:
            cv = np.asarray(self.covariance_views, dtype=np.float64).reshape(4, 4)
            object.__setattr__(self, "covariance_views", frozen(cv))
        object.__setattr__(self, "centroid", frozen(np.asarray(self.centroid, float).reshape(3)))
        object.__setattr__(self, "views", tuple(self.views))

    @property
    def coefficients(self) -> np.ndarray:
        """(4,) ``(A, B, C, D)`` with ``A x + B y + C z + D = 0``."""
        return np.append(self.normal, self.d)

    def signed_distance(self, points: Any) -> np.ndarray:
        """(n,) signed distances ``n·x + d`` of (n, 3) camera-frame points."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        return pts @ self.normal + self.d

    def angle_std_deg(self) -> float:
        """RMS standard deviation of the normal's direction, degrees (from ``covariance``)."""
        return math.degrees(math.sqrt(max(float(np.trace(self.covariance[:3, :3])), 0.0) / 2))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (``plane.json``)."""
        return {
            "normal": self.normal.tolist(),
            "d": self.d,
            "convention": "normal . x + d = 0, camera frame",
            "unit": self.unit,
            "covariance": self.covariance.tolist(),
            "covariance_views": (
                None if self.covariance_views is None else self.covariance_views.tolist()
            ),
            "rms": self.rms,
            "sigma0": self.sigma0,
            "n_points": self.n_points,
            "n_views": self.n_views,
            "centroid": self.centroid.tolist(),
            "views": [v.to_dict() for v in self.views],
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> LaserPlaneFit:
        """Inverse of :meth:`to_dict`.

        Raises:
            ValidationError: a missing key or a malformed value.
        """
        try:
            return cls(
                normal=np.asarray(d["normal"], dtype=np.float64),
                d=float(d["d"]),
                covariance=np.asarray(d["covariance"], dtype=np.float64),
                rms=float(d.get("rms", float("nan"))),
                sigma0=float(d.get("sigma0", float("nan"))),
                n_points=int(d.get("n_points", 0)),
                n_views=int(d.get("n_views", 0)),
                views=tuple(ViewResidual.from_dict(v) for v in d.get("views", ())),
                covariance_views=(
                    None
                    if d.get("covariance_views") is None
                    else np.asarray(d["covariance_views"], dtype=np.float64)
                ),
                unit=str(d.get("unit", "") or ""),
                centroid=np.asarray(d.get("centroid", (0.0, 0.0, 0.0)), dtype=np.float64),
            )
        except (KeyError, TypeError, ValueError) as exc:
            if isinstance(exc, ValidationError):
                raise
            raise ValidationError(f"not a laser plane: {exc!r}") from exc


# ----------------------------------------------------------------------------------------------
# geometry


def camera_rays(camera: Camera, uv: Any) -> np.ndarray:
    """(n, 3) camera-frame ray directions ``(x, y, 1)`` through (n, 2) distorted pixels."""
    xy = camera.pixels_to_normalized(np.asarray(uv, dtype=np.float64).reshape(-1, 2))
    return np.column_stack([xy, np.ones(len(xy))])


def board_stripe_points(
    stripe: StripeLike,
    camera: Camera,
    pose: RigidTransform,
    board: CalibrationBoard,
    *,
    margin: float | None = None,
) -> np.ndarray:
    """Stripe centres on the board: (k, 3) camera-frame points.

    Args:
        stripe: the stripe centres of one image (``uv`` (n, 2) pixels).
        camera: the calibrated camera (intrinsics and distortion; its pose is ignored).
        pose: board to camera (``x_c = R x_b + t``).
        board: the board (its grid's extent, in the board's unit).
        margin: how far beyond the outer grid points a stripe point may lie on the board,
            board unit; default half the grid spacing.

    Returns:
        the ray-board intersections whose board coordinates lie inside the grid rectangle
        grown by ``margin`` (points behind the camera or on rays parallel to the board dropped).
    """
    uv = np.asarray(stripe.uv, dtype=np.float64).reshape(-1, 2)
    if len(uv) == 0:
        return np.empty((0, 3))
    rays = camera_rays(camera, uv)
    nb = pose.R[:, 2]
    num = float(nb @ pose.t)
    den = rays @ nb
    with np.errstate(divide="ignore", invalid="ignore"):
        s = num / den
    ok = np.isfinite(s) & (s > 0) & (np.abs(den) > 1e-12)
    X = rays[ok] * s[ok, None]
    Xb = (X - pose.t) @ pose.R
    obj = board.object_points()
    m = 0.5 * board.square if margin is None else float(margin)
    lo = obj[:, :2].min(axis=0) - m
    hi = obj[:, :2].max(axis=0) + m
    inside = np.all((Xb[:, :2] >= lo) & (Xb[:, :2] <= hi), axis=1)
    return X[inside]


def board_pose(
    image: Any, camera: Camera, board: CalibrationBoard, *, name: str = "image"
) -> tuple[RigidTransform | None, str | None]:
    """Board to camera pose from one image (detection + ``cv2.solvePnP``), or (None, reason)."""
    det = detect_pattern(image, board, name=name)
    if det.points is None:
        return None, det.reason
    obj = board.object_points()
    ok, rvec, tvec = cv2.solvePnP(
        obj, det.points.reshape(-1, 1, 2), camera.K, camera.dist, flags=cv2.SOLVEPNP_ITERATIVE
    )
    if not ok:
        return None, "solvePnP failed"
    R, _ = cv2.Rodrigues(rvec)
    return RigidTransform(R, np.asarray(tvec, dtype=np.float64).ravel()), None


# ----------------------------------------------------------------------------------------------
# plane fit


def _tls(pts: np.ndarray) -> tuple[np.ndarray, float, np.ndarray, np.ndarray]:
    """PCA plane: unit normal n, d (n·x + d = 0, d <= 0), centroid, eigenvalues ascending."""
    c = pts.mean(axis=0)
    q = pts - c
    w, V = np.linalg.eigh(q.T @ q / len(pts))
    n = V[:, 0]
    d = -float(n @ c)
    if d > 0:
        n, d = -n, -d
    return n, d, c, w


def _basis(n: np.ndarray) -> np.ndarray:
    a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(n, a)
    u /= np.linalg.norm(u)
    return np.stack([u, np.cross(n, u)])


def _plane_covariances(
    n: np.ndarray, c: np.ndarray, pts: np.ndarray, labels: np.ndarray
) -> tuple[np.ndarray, np.ndarray | None, float]:
    """(4, 4) residual covariance, (4, 4) view-cluster covariance (or None), sigma0."""
    uv = _basis(n)
    q = pts - c
    r = q @ n
    J = np.column_stack([q @ uv[0], q @ uv[1], -np.ones(len(pts))])
    m = len(pts)
    sigma0 = float(np.sqrt(np.sum(r**2) / (m - 3))) if m > 3 else float("nan")
    N = J.T @ J
    if np.linalg.cond(N) > 1e14:
        raise DegenerateGeometryError(
            "the laser plane is undetermined: the stripe points of all views lie on one line "
            "(give views at different board orientations)"
        )
    Ninv = np.linalg.inv(N)
    G = np.zeros((4, 3))
    G[:3, 0], G[:3, 1] = uv[0], uv[1]
    G[3] = [-c @ uv[0], -c @ uv[1], -1.0]
    cov = G @ (sigma0**2 * Ninv) @ G.T
    groups = np.unique(labels)
    cov_views = None
    if len(groups) >= 3:
        B = np.zeros((3, 3))
        for g in groups:
            sel = labels == g
            s = J[sel].T @ r[sel]
            B += np.outer(s, s)
        k = len(groups)
        cov_views = G @ (k / (k - 1) * Ninv @ B @ Ninv) @ G.T
    return cov, cov_views, sigma0


def _check_spread(pts: np.ndarray, w: np.ndarray) -> None:
    # the points must span a plane: the second axis of their spread well above the noise
    if len(pts) < 3 or math.sqrt(max(w[1], 0.0)) <= 10.0 * math.sqrt(max(w[0], 0.0)) + 1e-12 * (
        1.0 + math.sqrt(max(w[2], 0.0))
    ):
        raise DegenerateGeometryError(
            f"the laser plane is undetermined: the {len(pts)} stripe points of the usable views "
            "lie on one line (the laser line must cross the board at different poses, not "
            "along one line)"
        )


def fit_laser_plane(
    view_points: Sequence[Any],
    *,
    names: Sequence[str] | None = None,
    reject: float | None = 3.0,
    min_points: int = 10,
    unit: str = "",
) -> LaserPlaneFit:
    """One plane through the 3D stripe points of several views, with robust view rejection.

    Args:
        view_points: per view, (k, 3) camera-frame points (k may be 0).
        names: one name per view (default ``view<i>``).
        reject: drop views whose RMS distance exceeds ``reject`` times the median view RMS
            (worst first, refitting each time); None keeps all.
        min_points: a view with fewer points is not used.
        unit: the points' length unit.

    Raises:
        DegenerateGeometryError: fewer than 2 usable views, or all points on one line.
    """
    pts_list = [np.asarray(p, dtype=np.float64).reshape(-1, 3) for p in view_points]
    labels_txt = [f"view{i}" for i in range(len(pts_list))] if names is None else list(names)
    if len(labels_txt) != len(pts_list):
        raise ValidationError(f"`names` has {len(labels_txt)} entries for {len(pts_list)} views")
    if reject is not None and not reject > 1:
        raise ValidationError(f"`reject` must be > 1 (times the median view RMS), got {reject!r}")
    reasons: dict[int, str] = {}
    for i, p in enumerate(pts_list):
        if len(p) < min_points:
            reasons[i] = f"only {len(p)} stripe points on the board (need {min_points})"
    used = [i for i in range(len(pts_list)) if i not in reasons]
    if len(used) < 2:
        raise DegenerateGeometryError(
            f"{len(used)} usable view(s) of the board crossed by the laser line: the plane needs "
            f"at least 2 (with at least {min_points} stripe points on the board each)"
        )

    def fit(idx: list[int]) -> tuple[np.ndarray, float, np.ndarray, np.ndarray, np.ndarray]:
        pts = np.concatenate([pts_list[i] for i in idx])
        lab = np.concatenate([np.full(len(pts_list[i]), i) for i in idx])
        n, d, c, w = _tls(pts)
        _check_spread(pts, w)
        return n, d, c, pts, lab

    n, d, c, pts, lab = fit(used)
    while reject is not None and len(used) > 2:
        rms = np.array([math.sqrt(np.mean((pts_list[i] @ n + d) ** 2)) for i in used])
        worst = int(np.argmax(rms))
        others = np.delete(rms, worst)
        if rms[worst] <= reject * max(float(np.median(others)), 1e-300):
            break
        i = used.pop(worst)
        reasons[i] = (
            f"its points disagree with the other views' plane (RMS {rms[worst]:.3g} vs median "
            f"{float(np.median(others)):.3g})"
        )
        n, d, c, pts, lab = fit(used)
    cov, cov_views, sigma0 = _plane_covariances(n, c, pts, lab)
    views = []
    for i, p in enumerate(pts_list):
        if len(p):
            r = p @ n + d
            rms_i, mean_i = float(np.sqrt(np.mean(r**2))), float(np.mean(r))
        else:
            rms_i = mean_i = float("nan")
        views.append(ViewResidual(labels_txt[i], len(p), rms_i, mean_i, i in used, reasons.get(i)))
    r_all = pts @ n + d
    return LaserPlaneFit(
        normal=n,
        d=d,
        covariance=cov,
        rms=float(np.sqrt(np.mean(r_all**2))),
        sigma0=sigma0,
        n_points=len(pts),
        n_views=len(used),
        views=tuple(views),
        covariance_views=cov_views,
        unit=unit,
        centroid=c,
    )


def _extract(image: Any, options: Mapping[str, Any]) -> StripeLike:
    stripe_mod = importlib.import_module("meshwright.laser.stripe")
    out: StripeLike = stripe_mod.extract_stripes(image, **dict(options))
    return out


def _load(item: Any, *, color: bool) -> np.ndarray:
    if isinstance(item, np.ndarray):
        return item
    if not color:
        return read_gray_image(item)
    read_gray_image(item)  # the same checks and messages for a missing / undecodable file
    bgr = cv2.imread(str(item), cv2.IMREAD_COLOR)
    if bgr is None:  # pragma: no cover - read_gray_image decoded it
        raise ValidationError(f"cannot read {item}")
    return np.ascontiguousarray(bgr[:, :, ::-1])


def calibrate_laser_plane(
    images: Sequence[Any] | None,
    camera: Camera,
    board: CalibrationBoard,
    *,
    board_images: Sequence[Any] | None = None,
    poses: Sequence[RigidTransform | None] | None = None,
    stripes: Sequence[StripeLike] | None = None,
    stripe_options: Mapping[str, Any] | None = None,
    names: Sequence[str] | None = None,
    margin: float | None = None,
    reject: float | None = 3.0,
    min_points: int = 10,
    unit: str = "",
    background: bool = True,
) -> LaserPlaneFit:
    """The laser plane from views of the calibration board crossed by the laser line.

    Args:
        images: per view, the image with the laser line (path or RGB/grey array); may be None
            when both ``stripes`` and ``poses`` (or ``board_images``) are given.
        camera: the calibrated camera (K, distortion; its pose is ignored: results are in the
            camera frame, in the board's unit).
        board: the calibration board (chessboard or circle grid; ``square`` in the unit wanted).
        board_images: per view, an image of the same pose without the line, to find the board
            in (default: ``images``).
        poses: per view, the board-to-camera pose (e.g. a Zhang calibration's); None entries
            (or None) are found by detection + ``solvePnP``.
        stripes: per view, the stripe centres (``StripePoints``); default
            ``extract_stripes(image, **stripe_options)``.
        stripe_options: keyword options of ``extract_stripes``.
        names: view names in the result (default: file names or ``view<i>``).
        margin, reject, min_points: see :func:`board_stripe_points` and :func:`fit_laser_plane`.
        unit: the board's length unit.
        background: with ``board_images``, pass each as the ``background`` frame of
            ``extract_stripes`` (the same scene without the line: ambient light, the board's
            print and a saturated white line core then do not bias the centre).

    Returns:
        :class:`LaserPlaneFit`, with per-view residuals (views without a board or stripe kept,
        with the reason).

    Raises:
        DegenerateGeometryError: fewer than 2 usable views, or all stripe points on one line.
        ValidationError: inconsistent numbers of images, poses, stripes or names.
    """
    counts = {
        k: len(v)
        for k, v in (("images", images), ("board_images", board_images), ("poses", poses))
        if v is not None
    }
    if stripes is not None:
        counts["stripes"] = len(stripes)
    if not counts:
        raise ValidationError("give `images`, or `stripes` with `poses` or `board_images`")
    if len(set(counts.values())) != 1:
        raise ValidationError(
            "one entry per view is needed: got " + ", ".join(f"{v} {k}" for k, v in counts.items())
        )
    n_views = next(iter(counts.values()))
    if names is None:
        src = images if images is not None else board_images
        names = [
            Path(src[i]).name
            if src is not None and isinstance(src[i], str | os.PathLike)
            else f"view{i}"
            for i in range(n_views)
        ]
    view_points: list[np.ndarray] = []
    reasons: dict[int, str] = {}
    for i in range(n_views):
        pose = poses[i] if poses is not None else None
        if pose is None:
            src_img = (board_images or images or [None] * n_views)[i]
            if src_img is None:
                raise ValidationError(f"view {names[i]}: no pose and no image to find it")
            pose, why = board_pose(_load(src_img, color=False), camera, board, name=names[i])
            if pose is None:
                reasons[i] = f"board not found: {why}"
                view_points.append(np.empty((0, 3)))
                continue
        if stripes is not None:
            stripe = stripes[i]
        else:
            if images is None:
                raise ValidationError("give `images` (with the line) or `stripes`")
            opts = dict(stripe_options or {})
            if background and board_images is not None and "background" not in opts:
                opts["background"] = _load(board_images[i], color=True)
            stripe = _extract(_load(images[i], color=True), opts)
        view_points.append(board_stripe_points(stripe, camera, pose, board, margin=margin))
    fit = fit_laser_plane(view_points, names=names, reject=reject, min_points=min_points, unit=unit)
    if reasons:
        views = tuple(
            ViewResidual(v.name, 0, v.rms, v.mean, False, reasons[i]) if i in reasons else v
            for i, v in enumerate(fit.views)
        )
        fit = dataclasses.replace(fit, views=views)
    return fit
