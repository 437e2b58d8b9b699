"""Stereo rectification (seed 003 e): both images turned so that epipolar lines are pixel rows.

:func:`rectify_rig` wraps OpenCV's ``stereoRectify`` (Bouguet's method: each camera turned by
half the relative rotation, then both about their common baseline) and
``initUndistortRectifyMap``, which also removes the lens distortion of seed 003 b in the same
resampling. The result, :class:`RectifiedRig`, holds ``R1, R2`` (original to rectified camera
frames), ``P1, P2`` (rectified projections), ``Q`` (disparity-to-depth matrix), the float32
remap tables, the two rectified cameras (no distortion, shared ``fx = fy``, same rows), the
baseline and ``doffs = cx_right - cx_left`` (0 with ``zero_disparity``, Middlebury's ``doffs``
otherwise; depth ``Z = f B / (d + doffs)``).

The seed asks that the rectified right intrinsics equal the left's (``K2' = K1``): up to the
principal point's x (``doffs``) that is what ``stereoRectify`` returns.

:class:`StereoGeometry` is the small part of a rectified rig that reprojection
(:mod:`meshwright.stereo.reproject`) needs; it can also describe pairs that come rectified
already (Middlebury, :func:`meshwright.synth.stereo.rectified_stereo_pair`).

Hand-written here: the rig checks (horizontal rig, right camera on the right), the mapping of
pixels through the rectification (Newton undistortion of :mod:`meshwright.core.camera`, then
``R1``/``P1``: more precise than ``cv2.undistortPoints``' fixed-point iteration), the
vertical-disparity check of board corners, and the epipolar-lines picture. The relative
rotation goes to ``stereoRectify`` as a rotation vector from scipy: OpenCV's own conversion
of a matrix treats rotations below 1e-5 rad as none.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from meshwright.core.camera import Camera
from meshwright.core.checks import check_array, check_rotation, frozen
from meshwright.core.errors import DegenerateGeometryError, ValidationError
from meshwright.core.linalg import rows_times

INTERPOLATIONS = {
    "nearest": cv2.INTER_NEAREST,
    "linear": cv2.INTER_LINEAR,
    "cubic": cv2.INTER_CUBIC,
    "lanczos": cv2.INTER_LANCZOS4,
}


def _size_text(size: tuple[int, int]) -> str:
    return f"{size[0]}x{size[1]}"


def check_image(image: Any, name: str) -> np.ndarray:
    """An image as a contiguous (h, w) or (h, w, 3) uint8 array, or a ValidationError naming it."""
    arr = np.asarray(image)
    if arr.ndim not in (2, 3) or (arr.ndim == 3 and arr.shape[2] != 3) or min(arr.shape[:2]) < 1:
        raise ValidationError(
            f"`{name}` must be an (h, w) grey or (h, w, 3) RGB image, got shape {arr.shape}"
        )
    if arr.dtype != np.uint8:
        raise ValidationError(f"`{name}` must be uint8, got dtype {arr.dtype}")
    return np.ascontiguousarray(arr)


def image_size_of(image: np.ndarray) -> tuple[int, int]:
    """(width, height) of an (h, w[, c]) image, px."""
    return int(image.shape[1]), int(image.shape[0])


@dataclass(frozen=True, eq=False)
class StereoGeometry:
    """What reprojection needs of a rectified pair (seed 003 eq. 9-11).

    Attributes:
        camera: the rectified left camera: no distortion, ``K`` with ``fx``, ``fy``, ``cx``,
            ``cy`` in px, posed world to rectified-left frame (``x_rect = R x_w + t``).
        baseline: distance between the projection centres, > 0, in the rig's unit.
        doffs: ``cx_right - cx_left`` of the rectified cameras, px (Middlebury's ``doffs``);
            depth is ``Z = fx * baseline / (d + doffs)``.
        R1: (3, 3) float64 rotation from the original left camera frame to the rectified one
            (identity for pairs taken rectified).
        unit: length unit of ``baseline`` and of the points ("m", "mm", ...), or None.
    """

    camera: Camera
    baseline: float
    doffs: float = 0.0
    R1: np.ndarray = field(default_factory=lambda: np.eye(3))
    unit: str | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.camera, Camera):
            raise ValidationError(f"`camera` must be a Camera, got {type(self.camera).__name__}")
        if np.any(self.camera.dist) or self.camera.K[0, 1] != 0:
            raise ValidationError(
                "`camera` must be a rectified camera: no distortion and no skew "
                f"(dist={self.camera.dist.tolist()}, skew={self.camera.K[0, 1]})"
            )
        b = float(self.baseline)
        if not math.isfinite(b) or b <= 0:
            raise ValidationError(f"`baseline` must be a finite number > 0, got {self.baseline!r}")
        d = float(self.doffs)
        if not math.isfinite(d):
            raise ValidationError(f"`doffs` must be finite (px), got {self.doffs!r}")
        object.__setattr__(self, "baseline", b)
        object.__setattr__(self, "doffs", d)
        object.__setattr__(self, "R1", check_rotation(self.R1, "R1"))

    @property
    def Q(self) -> np.ndarray:
        """(4, 4) float64 disparity-to-depth matrix: ``[X Y Z W]^T = Q [x y d 1]^T``.

        OpenCV's ``stereoRectify`` Q when ``fx = fy`` (``Q[1, 1] = fx / fy`` otherwise).
        """
        K = self.camera.K
        fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
        b = self.baseline
        return np.array(
            [
                [1.0, 0.0, 0.0, -cx],
                [0.0, fx / fy, 0.0, -cy * fx / fy],
                [0.0, 0.0, 0.0, fx],
                [0.0, 0.0, 1.0 / b, self.doffs / b],
            ]
        )


@dataclass(frozen=True, eq=False)
class RectifiedRig:
    """A stereo rig ready to rectify images (see the module docstring).

    Attributes:
        left, right: the original cameras (with distortion, world poses).
        image_size: (width, height) of the input images, px.
        R1, R2: (3, 3) float64 rotations from the original to the rectified camera frames.
        P1, P2: (3, 4) float64 rectified projections (rectified-left frame to pixels);
            ``P2[0, 3] = -fx * baseline``.
        Q: (4, 4) float64 disparity-to-depth matrix (OpenCV's).
        map_left, map_right: (h, w, 2) float32 remap tables: source pixel (x, y) of every
            rectified pixel.
        left_rectified, right_rectified: the rectified cameras (no distortion), world poses.
        roi_left, roi_right: (x, y, width, height) of the rectified images' all-valid regions.
        alpha: OpenCV's free-scaling parameter used (0: only valid pixels, 1: all source
            pixels kept).
    """

    left: Camera
    right: Camera
    image_size: tuple[int, int]
    R1: np.ndarray
    R2: np.ndarray
    P1: np.ndarray
    P2: np.ndarray
    Q: np.ndarray
    map_left: np.ndarray
    map_right: np.ndarray
    left_rectified: Camera
    right_rectified: Camera
    roi_left: tuple[int, int, int, int]
    roi_right: tuple[int, int, int, int]
    alpha: float

    def __post_init__(self) -> None:
        for name in ("R1", "R2", "P1", "P2", "Q"):
            object.__setattr__(self, name, frozen(np.asarray(getattr(self, name), np.float64)))
        for name in ("map_left", "map_right"):
            object.__setattr__(self, name, frozen(np.asarray(getattr(self, name), np.float32)))

    @property
    def baseline(self) -> float:
        """Distance between the projection centres, in the rig's unit (``-P2[0,3] / P2[0,0]``)."""
        return float(-self.P2[0, 3] / self.P2[0, 0])

    @property
    def doffs(self) -> float:
        """``cx_right - cx_left`` of the rectified cameras, px (0 with ``zero_disparity``)."""
        return float(self.P2[0, 2] - self.P1[0, 2])

    @property
    def focal(self) -> float:
        """Rectified focal length (``fx = fy``), px."""
        return float(self.P1[0, 0])

    def geometry(self, *, unit: str | None = None) -> StereoGeometry:
        """The :class:`StereoGeometry` of this rig, for reprojection."""
        return StereoGeometry(self.left_rectified, self.baseline, self.doffs, self.R1, unit)

    def check_images(self, left: np.ndarray, right: np.ndarray) -> None:
        """Raise a ValidationError unless both (h, w[, c]) images have the rig's size."""
        for side, img in (("left", left), ("right", right)):
            size = image_size_of(img)
            if size != self.image_size:
                raise ValidationError(
                    f"the {side} image is {_size_text(size)} px but the rig was calibrated for "
                    f"{_size_text(self.image_size)} px images: use the rig file made for these "
                    "images (or resize them to the calibration size)"
                )


def _check_rig_cameras(
    left: Camera, right: Camera, image_size: Any
) -> tuple[tuple[int, int], np.ndarray, np.ndarray]:
    for side, cam in (("left", left), ("right", right)):
        if not isinstance(cam, Camera):
            raise ValidationError(f"`{side}` must be a Camera, got {type(cam).__name__}")
    sizes = {(left.width, left.height), (right.width, right.height)}
    if len(sizes) != 1:
        raise ValidationError(
            f"the rig's cameras have different image sizes (left {left.width}x{left.height}, "
            f"right {right.width}x{right.height}); rectification needs one size"
        )
    cam_size = (left.width, left.height)
    if image_size is None:
        size = cam_size
    else:
        try:
            size = (int(image_size[0]), int(image_size[1]))
        except (TypeError, ValueError, IndexError):
            raise ValidationError(
                f"`image_size` must be (width, height) in px, got {image_size!r}"
            ) from None
        if size != cam_size:
            raise ValidationError(
                f"`image_size` {_size_text(size)} does not match the cameras' "
                f"{_size_text(cam_size)} px: the rig was calibrated for other images"
            )
    R = right.R @ left.R.T
    T = right.t - R @ left.t
    b = float(np.linalg.norm(T))
    if b <= 1e-12 * max(1.0, float(np.abs(left.t).max(initial=0.0))):
        raise DegenerateGeometryError(
            "the two cameras share one projection centre (baseline 0): no stereo"
        )
    if abs(T[0]) < max(abs(T[1]), abs(T[2])):
        raise DegenerateGeometryError(
            "the rig is not horizontal: the baseline T = "
            f"{np.round(T, 6).tolist()} is not mostly along x; rotate the images so the "
            "cameras stand side by side"
        )
    if T[0] > 0:
        raise DegenerateGeometryError(
            "the 'right' camera stands left of the 'left' camera (T_x > 0): swap the two "
            "cameras (and their images)"
        )
    return size, R, T


def rectify_rig(
    left: Camera,
    right: Camera,
    image_size: Any = None,
    *,
    alpha: float = 0.0,
    zero_disparity: bool = True,
) -> RectifiedRig:
    """Rectify a horizontal stereo rig (OpenCV ``stereoRectify``, Bouguet).

    Args:
        left, right: calibrated cameras (world poses, Brown distortion); the right camera must
            stand to the right (``+x`` of the left camera, baseline mostly along x).
        image_size: (width, height) px of the images to rectify; default (and required
            value): the cameras' size.
        alpha: free scaling in [0, 1]: 0 keeps only pixels valid in both images (zoomed in),
            1 keeps every source pixel (black borders); -1 lets OpenCV choose.
        zero_disparity: give both rectified cameras the same principal point (``doffs = 0``);
            False keeps them apart (Middlebury-style ``doffs``).

    Returns:
        RectifiedRig with maps, rectified cameras, baseline (the cameras' unit) and doffs (px).

    Raises:
        ValidationError: cameras of different sizes, ``image_size`` not the cameras', bad alpha.
        DegenerateGeometryError: zero baseline, a vertical rig, or the cameras swapped.
    """
    size, R, T = _check_rig_cameras(left, right, image_size)
    a = float(alpha)
    if not (a == -1.0 or 0.0 <= a <= 1.0):
        raise ValidationError(f"`alpha` must be in [0, 1] (or -1 for OpenCV's choice), got {alpha}")
    flags = cv2.CALIB_ZERO_DISPARITY if zero_disparity else 0
    R1, R2, P1, P2, Q, roi1, roi2 = cv2.stereoRectify(
        np.array(left.K),
        np.array(left.dist),
        np.array(right.K),
        np.array(right.dist),
        size,
        # a rotation vector, not the matrix: OpenCV's matrix-to-vector Rodrigues drops
        # rotations below 1e-5 rad (1e-3 px row errors measured); scipy's keeps them
        Rotation.from_matrix(R).as_rotvec().reshape(3, 1),
        np.array(T).reshape(3, 1),  # (3,) fails inside OpenCV's gemm
        flags=flags,
        alpha=a,
    )
    if not (np.isfinite(P1).all() and np.isfinite(P2).all()) or abs(P2[1, 3]) > 1e-9 * abs(
        P2[0, 3]
    ):
        raise DegenerateGeometryError(
            "OpenCV's stereoRectify returned an unusable (non-horizontal) rectification"
        )
    maps = []
    for cam, Ri, Pi in ((left, R1, P1), (right, R2, P2)):
        m, _ = cv2.initUndistortRectifyMap(
            np.array(cam.K), np.array(cam.dist), Ri, Pi, size, cv2.CV_32FC2
        )
        maps.append(m)

    def rect_camera(cam: Camera, Ri: np.ndarray, Pi: np.ndarray, name: str) -> Camera:
        # the rectified camera frame is Ri times the original one: x_rect = Ri (R x_w + t)
        return Camera(size[0], size[1], Pi[:, :3], np.zeros(5), Ri @ cam.R, Ri @ cam.t, name=name)

    return RectifiedRig(
        left=left,
        right=right,
        image_size=size,
        R1=R1,
        R2=R2,
        P1=P1,
        P2=P2,
        Q=Q,
        map_left=maps[0],
        map_right=maps[1],
        left_rectified=rect_camera(left, R1, P1, f"{left.name or 'left'}_rectified"),
        right_rectified=rect_camera(right, R2, P2, f"{right.name or 'right'}_rectified"),
        roi_left=tuple(int(v) for v in roi1),  # type: ignore[arg-type]
        roi_right=tuple(int(v) for v in roi2),  # type: ignore[arg-type]
        alpha=a,
    )


def rectify_pair(
    rig: RectifiedRig, left: Any, right: Any, *, interpolation: str = "linear"
) -> tuple[np.ndarray, np.ndarray]:
    """Resample a stereo pair into the rectified views (distortion removed too).

    Args:
        rig: from :func:`rectify_rig`.
        left, right: (h, w) grey or (h, w, 3) RGB uint8 images of the rig's size.
        interpolation: ``nearest``, ``linear``, ``cubic`` or ``lanczos``.

    Returns:
        (left, right) rectified images, same shape and dtype as the inputs; pixels that map
        outside the source image are 0.

    Raises:
        ValidationError: images not of the rig's size (naming both sizes), not uint8, or an
            unknown interpolation.
    """
    if not isinstance(rig, RectifiedRig):
        raise ValidationError(f"`rig` must be a RectifiedRig, got {type(rig).__name__}")
    if interpolation not in INTERPOLATIONS:
        raise ValidationError(
            f"`interpolation` must be one of {', '.join(INTERPOLATIONS)}, got {interpolation!r}"
        )
    li, ri = check_image(left, "left"), check_image(right, "right")
    rig.check_images(li, ri)
    flag = INTERPOLATIONS[interpolation]
    out = tuple(
        np.asarray(cv2.remap(img, np.asarray(m), None, flag, borderMode=cv2.BORDER_CONSTANT))
        for img, m in ((li, rig.map_left), (ri, rig.map_right))
    )
    return out[0], out[1]


def rectify_points(rig: RectifiedRig, pixels: Any, *, side: str = "left") -> np.ndarray:
    """Map (n, 2) float64 pixels of an original (distorted) image into its rectified image.

    Undistortion by Newton iteration (:meth:`Camera.pixels_to_normalized`), rotation by
    ``R1`` / ``R2``, projection by ``P1`` / ``P2``: the same mapping as
    ``cv2.undistortPoints(pixels, K, dist, R=R1, P=P1)``, without its fixed-point error.

    Returns:
        (n, 2) float64 rectified pixels; NaN where the undistortion has no valid root.
    """
    if side not in ("left", "right"):
        raise ValidationError(f"`side` must be 'left' or 'right', got {side!r}")
    cam, Ri, Pi = (rig.left, rig.R1, rig.P1) if side == "left" else (rig.right, rig.R2, rig.P2)
    uv = check_array(pixels, "pixels", shape=(None, 2), dtype=np.float64)
    xy = cam.pixels_to_normalized(uv)
    rays = rows_times(np.column_stack([xy, np.ones(len(xy))]), Ri.T)
    proj = rows_times(rays, Pi[:, :3].T)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.asarray(proj[:, :2] / proj[:, 2:3])


@dataclass(frozen=True)
class VerticalDisparity:
    """|y_left - y_right| of matched points in a rectified pair, px.

    Attributes:
        mean, rms, max: statistics over the ``n`` matched points, px.
        n: number of matched points.
    """

    mean: float
    rms: float
    max: float
    n: int

    def as_dict(self) -> dict[str, float | int]:
        """JSON-ready dict (values in px)."""
        return {"mean_px": self.mean, "rms_px": self.rms, "max_px": self.max, "n": self.n}


def vertical_disparity(left_points: Any, right_points: Any) -> VerticalDisparity:
    """Statistics of ``|y_left - y_right|`` for (n, 2) matched rectified pixels (rows = n).

    Raises:
        ValidationError: shapes differ, non-finite values, or no points.
    """
    lp = check_array(left_points, "left_points", shape=(None, 2), dtype=np.float64)
    rp = check_array(right_points, "right_points", shape=(len(lp), 2), dtype=np.float64)
    if len(lp) == 0:
        raise ValidationError("`left_points` is empty: no matched points to check")
    dy = np.abs(lp[:, 1] - rp[:, 1])
    return VerticalDisparity(
        float(dy.mean()), float(np.sqrt(np.mean(dy**2))), float(dy.max()), len(dy)
    )


@dataclass(frozen=True)
class BoardRectificationCheck:
    """Vertical disparity of a chessboard's corners after rectification.

    Attributes:
        detected: corners detected in both rectified images (detection noise included), or
            None when the board is not found in both.
        mapped: corners detected in the original images and mapped through the rectification
            (:func:`rectify_points`): the rectification's own error, or None when the board is
            not found in both originals.
    """

    detected: VerticalDisparity | None
    mapped: VerticalDisparity | None

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready dict (px)."""
        return {
            "detected_in_rectified": None if self.detected is None else self.detected.as_dict(),
            "mapped_from_original": None if self.mapped is None else self.mapped.as_dict(),
        }


def board_rectification_check(
    rig: RectifiedRig,
    left: Any,
    right: Any,
    left_rectified: Any,
    right_rectified: Any,
    *,
    pattern: Any = (9, 6),
) -> BoardRectificationCheck:
    """Check a rectification on a chessboard seen in a pair (seed 003 Fig. 4, measured).

    Args:
        rig: the rectified rig.
        left, right: the original images, (h, w[, 3]) uint8.
        left_rectified, right_rectified: the same images after :func:`rectify_pair`.
        pattern: chessboard inner corners (cols, rows) or ``"9x6"``.

    Returns:
        BoardRectificationCheck; either part is None where the board is not found in both.
    """
    from meshwright.calib.board import CalibrationBoard, detect_pattern, parse_pattern

    board = CalibrationBoard(parse_pattern(pattern), 1.0)

    def both(a: Any, b: Any) -> tuple[np.ndarray, np.ndarray] | None:
        da = detect_pattern(a, board, name="left")
        db = detect_pattern(b, board, name="right")
        if da.points is None or db.points is None:
            return None
        return np.asarray(da.points), np.asarray(db.points)

    detected = mapped = None
    found = both(left_rectified, right_rectified)
    if found is not None:
        detected = vertical_disparity(*found)
    orig = both(left, right)
    if orig is not None:
        lp = rectify_points(rig, orig[0], side="left")
        rp = rectify_points(rig, orig[1], side="right")
        ok = np.isfinite(lp).all(axis=1) & np.isfinite(rp).all(axis=1)
        if ok.any():
            mapped = vertical_disparity(lp[ok], rp[ok])
    return BoardRectificationCheck(detected, mapped)


def epipolar_lines_image(
    left: Any, right: Any, *, spacing: int = 32, color: tuple[int, int, int] = (0, 255, 0)
) -> np.ndarray:
    """Side-by-side picture of a rectified pair with horizontal lines every ``spacing`` px.

    Args:
        left, right: (h, w) or (h, w, 3) uint8 rectified images of one size.
        spacing: distance between lines, px (>= 2).
        color: RGB line colour.

    Returns:
        (h, 2 w, 3) uint8 RGB picture.
    """
    li, ri = check_image(left, "left"), check_image(right, "right")
    if li.shape[:2] != ri.shape[:2]:
        raise ValidationError(
            f"the rectified images differ in size: {li.shape[:2]} and {ri.shape[:2]}"
        )
    if isinstance(spacing, bool) or not isinstance(spacing, int) or spacing < 2:
        raise ValidationError(f"`spacing` must be an integer >= 2 (px), got {spacing!r}")
    rgb = [img if img.ndim == 3 else np.repeat(img[:, :, None], 3, axis=2) for img in (li, ri)]
    out = np.concatenate(rgb, axis=1).copy()
    out[spacing // 2 :: spacing, :, :] = np.asarray(color, dtype=np.uint8)
    return out
