"""Chessboard views for camera and stereo calibration (Zhang's method, seed 003).

A planar board (inner-corner ``pattern`` (cols, rows), as OpenCV's ``patternSize``; squares of
``square`` metres; a white margin of ``border`` metres) is rendered at random, seeded poses by a
camera with known K and distortion. Board frame: x along the rows of corners (to the right in an
upright view), y down the columns, z = 0 on the board, +z pointing away from the camera; corner
``(i, j)`` (column i, row j) is at ``(i * square, j * square, 0)`` and the top-left square is
black. Poses map board to camera: ``x_c = R x_b + t`` (OpenCV's rvec/tvec).

Rendering is analytic: the pixel-centre rays (through the distortion, exactly) meet the board
plane; the checker is box-filtered over the pixel footprint in board coordinates (the footprint's
bounding box, from the Jacobian of the pixel-to-board map), using the closed-form integral of a
square wave. The filter is point-symmetric, so the saddle at each corner stays exactly at the
corner: OpenCV's ``findChessboardCorners`` + ``cornerSubPix`` land within ~0.05 px of the
ground truth (tests check < 0.3 px). Box filtering of a checker is a few lines; no library does
it for arbitrary distorted views, so it is written here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from meshwright.core.camera import Camera
from meshwright.core.checks import check_positive, frozen
from meshwright.core.errors import DegenerateGeometryError, ValidationError
from meshwright.core.transform import RigidTransform
from meshwright.synth.parts import rows_times
from meshwright.synth.render import pixel_grid
from meshwright.synth.viewpoints import StereoRig, intrinsics, stereo_rig


@dataclass(frozen=True)
class Chessboard:
    """A printed chessboard.

    Attributes:
        pattern: (cols, rows) inner corners, OpenCV's ``patternSize``.
        square: square side, metres.
        border: white margin around the outer squares, metres.
        black, white: reflectance of the black and white squares.
    """

    pattern: tuple[int, int] = (9, 6)
    square: float = 0.025
    border: float = 0.025
    black: float = 0.06
    white: float = 0.85

    def __post_init__(self) -> None:
        try:
            cols, rows = (int(x) for x in self.pattern)
        except (TypeError, ValueError):
            raise ValidationError(f"`pattern` must be (cols, rows), got {self.pattern!r}") from None
        if cols < 2 or rows < 2:
            raise ValidationError(
                f"`pattern` needs >= 2 inner corners each way, got {(cols, rows)}"
            )
        object.__setattr__(self, "pattern", (cols, rows))
        object.__setattr__(self, "square", check_positive(self.square, "square"))
        object.__setattr__(self, "border", check_positive(self.border, "border"))

    @property
    def n_corners(self) -> int:
        return self.pattern[0] * self.pattern[1]

    def object_points(self) -> np.ndarray:
        """(cols * rows, 3) float64 corners in the board frame, row by row, metres."""
        cols, rows = self.pattern
        j, i = np.mgrid[0:rows, 0:cols]
        return np.column_stack([i.ravel(), j.ravel(), np.zeros(i.size)]) * self.square

    def paper(self) -> np.ndarray:
        """(2, 2) float64 [[x0, y0], [x1, y1]] extent of the paper in the board frame, metres."""
        cols, rows = self.pattern
        s, b = self.square, self.border
        return np.array([[-s - b, -s - b], [cols * s + b, rows * s + b]])

    def center(self) -> np.ndarray:
        """(3,) centre of the corner grid in the board frame."""
        cols, rows = self.pattern
        return np.array([(cols - 1) * self.square / 2, (rows - 1) * self.square / 2, 0.0])

    def reflectance(
        self, x: np.ndarray, y: np.ndarray, wx: np.ndarray, wy: np.ndarray, background: float
    ) -> np.ndarray:
        """Box-filtered reflectance at board points (x, y) over boxes of size (wx, wy), metres."""
        cols, rows = self.pattern
        s = self.square
        sq = _coverage(x, wx, -s, cols * s) * _coverage(y, wy, -s, rows * s)
        (px0, py0), (px1, py1) = self.paper()
        paper = _coverage(x, wx, px0, px1) * _coverage(y, wy, py0, py1)
        p_black = 0.5 * (1.0 + _square_wave_mean(x, wx, s) * _square_wave_mean(y, wy, s))
        checker = self.black * p_black + self.white * (1.0 - p_black)
        board = self.white * (1.0 - sq) + checker * sq
        return paper * board + (1.0 - paper) * background


def _coverage(x: np.ndarray, w: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Fraction of [x - w/2, x + w/2] inside [lo, hi] (a step for w = 0)."""
    half = 0.5 * w
    inside = (np.minimum(x + half, hi) - np.maximum(x - half, lo)).clip(0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.where(w > 0, inside / w, ((x >= lo) & (x <= hi)).astype(np.float64))
    return np.clip(frac, 0.0, 1.0)


def _square_wave_mean(x: np.ndarray, w: np.ndarray, s: float) -> np.ndarray:
    """Mean over [x - w/2, x + w/2] of g(x) = +1 where floor(x / s) is even, else -1."""

    def integral(z: np.ndarray) -> np.ndarray:  # antiderivative of g: a triangle wave
        m = np.mod(z, 2.0 * s)
        return np.where(m < s, m, 2.0 * s - m)

    with np.errstate(divide="ignore", invalid="ignore"):
        mean = (integral(x + 0.5 * w) - integral(x - 0.5 * w)) / w
    point = np.where(np.mod(np.floor(x / s), 2) == 0, 1.0, -1.0)
    return np.where(w > 1e-12 * s, mean, point)


def render_chessboard(
    board: Chessboard,
    camera: Camera,
    pose: RigidTransform,
    *,
    exposure: float = 1.0,
    background: float = 0.3,
    noise: float = 1.0,
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """(h, w) uint8 grey image of ``board`` at ``pose`` (board to camera) seen by ``camera``.

    ``camera``'s own pose is ignored (the board pose is relative to the camera). Brightness is
    ``255 * exposure * reflectance * (0.75 + 0.25 |cos|)`` with ``cos`` the angle between the
    board normal and the optical axis, plus Gaussian noise of ``noise`` digital numbers.
    """
    w, h = camera.width, camera.height
    xy = camera.pixels_to_normalized(pixel_grid(w, h))
    d = np.column_stack([xy, np.ones(len(xy))])
    normal = pose.R[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (normal @ pose.t) / rows_times(d, normal)
    good = np.isfinite(s) & (s > 0)
    pb = rows_times(np.where(good, s, 0.0)[:, None] * d - pose.t, pose.R)
    X = np.where(good, pb[:, 0], np.nan).reshape(h, w)
    Y = np.where(good, pb[:, 1], np.nan).reshape(h, w)
    dXv, dXu = np.gradient(X)
    dYv, dYu = np.gradient(Y)
    wx = np.nan_to_num(np.abs(dXu) + np.abs(dXv)).ravel()
    wy = np.nan_to_num(np.abs(dYu) + np.abs(dYv)).ravel()
    refl = board.reflectance(
        np.nan_to_num(X.ravel(), nan=1e9), np.nan_to_num(Y.ravel(), nan=1e9), wx, wy, background
    )
    cos = abs(normal[2])
    value = 255.0 * exposure * refl * (0.75 + 0.25 * cos)
    if noise:
        if rng is None:
            raise ValidationError("`rng` is needed when `noise` > 0")
        value = value + rng.normal(0.0, float(noise), size=value.shape)
    return np.clip(np.round(value), 0, 255).astype(np.uint8).reshape(h, w)


def _corner_pixels(camera: Camera, board: Chessboard, pose: RigidTransform) -> np.ndarray:
    cam0 = camera.replace(R=np.eye(3), t=np.zeros(3))
    return cam0.project(pose.apply(board.object_points()))


def _pose_ok(camera: Camera, board: Chessboard, pose: RigidTransform, margin: float) -> bool:
    """All corners and the paper's corners inside the image (with a margin), board facing."""
    (x0, y0), (x1, y1) = board.paper()
    paper = np.array([[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0]])
    pts = np.concatenate([board.object_points(), paper])
    pc = pose.apply(pts)
    if np.any(pc[:, 2] <= 0):
        return False
    view = pc[:-4].mean(axis=0)
    if abs(pose.R[:, 2] @ view) / np.linalg.norm(view) < math.cos(math.radians(70.0)):
        return False
    if pose.R[:, 2] @ view < 0:  # looking at the back of the board
        return False
    cam0 = camera.replace(R=np.eye(3), t=np.zeros(3))
    uv = cam0.project(pc)
    inside = (
        (uv[:, 0] >= margin)
        & (uv[:, 0] <= camera.width - 1 - margin)
        & (uv[:, 1] >= margin)
        & (uv[:, 1] <= camera.height - 1 - margin)
    )
    if not inside.all():
        return False
    # The distortion must be one-to-one there: pixels map back to their rays.
    back = cam0.pixels_to_normalized(uv)
    return bool(np.all(np.abs(back - pc[:, :2] / pc[:, 2:]) < 1e-9))


def chessboard_poses(
    board: Chessboard,
    cameras: Camera | tuple[Camera, ...],
    *,
    n_views: int,
    distance: tuple[float, float] | None = None,
    max_tilt_deg: float = 40.0,
    margin_px: float = 8.0,
    relative: tuple[RigidTransform, ...] = (),
    seed: int = 0,
) -> tuple[RigidTransform, ...]:
    """Random board-to-camera poses with the whole board inside every camera's image.

    Args:
        board: the board.
        cameras: the first camera, whose frame the poses are in (intrinsics only).
        n_views: number of poses.
        distance: (near, far) range of the board centre's depth, metres; default: where the
            board spans 45 % to 75 % of the image width.
        max_tilt_deg: largest angle between the board normal and the optical axis (about a
            random in-plane axis, uniform over the cap); the roll is up to +-20 deg.
        margin_px: the paper's corners stay this far inside the image.
        relative: for rigs, transforms from the first camera's frame to the other cameras'
            (paired with ``cameras[1:]``); each pose must also fit those cameras.
        seed: numpy ``default_rng`` seed.
    """
    cams = (cameras,) if isinstance(cameras, Camera) else tuple(cameras)
    if len(relative) != len(cams) - 1:
        raise ValidationError("`relative` needs one transform per camera after the first")
    if isinstance(n_views, bool) or not isinstance(n_views, int) or n_views < 1:
        raise ValidationError(f"`n_views` must be an integer >= 1, got {n_views!r}")
    cam = cams[0]
    (x0, _), (x1, _) = board.paper()
    if distance is None:
        d_far = cam.fx * (x1 - x0) / (0.45 * cam.width)
        distance = (0.6 * d_far, d_far)
    near, far = (check_positive(v, "distance") for v in distance)
    rng = np.random.default_rng(seed)
    poses: list[RigidTransform] = []
    tries = 0
    while len(poses) < n_views:
        tries += 1
        if tries > 2000 * n_views:
            raise DegenerateGeometryError(
                f"could not place {n_views} chessboard views inside the image(s); "
                "widen `distance` or lower `max_tilt_deg`"
            )
        axis = rng.uniform(0.0, 2.0 * math.pi)
        tilt = math.radians(max_tilt_deg) * math.sqrt(rng.uniform())
        roll = Rotation.from_euler("z", rng.uniform(-20.0, 20.0), degrees=True)
        tilted = Rotation.from_rotvec(tilt * np.array([math.cos(axis), math.sin(axis), 0.0]))
        R = (tilted * roll).as_matrix()
        depth = rng.uniform(near, far)
        u = rng.uniform(0.3, 0.7) * cam.width
        v = rng.uniform(0.3, 0.7) * cam.height
        ray = np.append(cam.pixels_to_normalized([[u, v]])[0], 1.0)
        pose = RigidTransform(R, depth * ray - R @ board.center())
        if not _pose_ok(cam, board, pose, margin_px):
            continue
        if all(
            _pose_ok(c, board, rel @ pose, margin_px)
            for c, rel in zip(cams[1:], relative, strict=True)
        ):
            poses.append(pose)
    return tuple(poses)


@dataclass(frozen=True, eq=False)
class ChessboardViews:
    """Rendered chessboard views and their ground truth.

    Attributes:
        images: (n, h, w) uint8 grey images.
        corners: (n, cols * rows, 2) float64 true corner pixels (distortion included), in the
            order of ``board.object_points()``.
        poses: n board-to-camera transforms.
        camera: the camera (true K and distortion; identity pose).
        board: the chessboard.
    """

    images: np.ndarray
    corners: np.ndarray
    poses: tuple[RigidTransform, ...]
    camera: Camera
    board: Chessboard

    def __post_init__(self) -> None:
        object.__setattr__(self, "images", frozen(np.asarray(self.images)))
        object.__setattr__(self, "corners", frozen(np.asarray(self.corners)))

    @property
    def pattern(self) -> tuple[int, int]:
        return self.board.pattern

    @property
    def square(self) -> float:
        return self.board.square

    def object_points(self) -> np.ndarray:
        """(cols * rows, 3) float64 board-frame corners, metres."""
        return self.board.object_points()


def default_calibration_camera(width: int = 640, height: int = 480) -> Camera:
    """A 640 x 480-class camera with visible distortion: fx = 1.0 w, fy = 1.002 fx,
    principal point off-centre, ``dist = (-0.12, 0.05, 8e-4, -5e-4, 0)``."""
    fx = 1.0 * width
    return intrinsics(
        width,
        height,
        fx=fx,
        fy=1.002 * fx,
        cx=0.5 * width + 0.012 * width,
        cy=0.5 * height - 0.015 * height,
        dist=(-0.12, 0.05, 8e-4, -5e-4, 0.0),
        name="camera",
    )


def chessboard_views(
    camera: Camera | None = None,
    *,
    board: Chessboard = Chessboard(),
    n_views: int = 12,
    distance: tuple[float, float] | None = None,
    max_tilt_deg: float = 40.0,
    exposure: float = 1.0,
    noise: float = 1.0,
    seed: int = 0,
) -> ChessboardViews:
    """Render ``n_views`` views of ``board`` by ``camera`` at random poses (seeded).

    Args:
        camera: intrinsics and distortion (pose ignored); default
            :func:`default_calibration_camera`.
        board, n_views, distance, max_tilt_deg: see :func:`chessboard_poses`.
        exposure: image brightness factor.
        noise: Gaussian sensor noise, digital numbers.
        seed: seeds the poses and the noise.
    """
    cam = default_calibration_camera() if camera is None else camera
    cam = cam.replace(R=np.eye(3), t=np.zeros(3))
    poses = chessboard_poses(
        board, cam, n_views=n_views, distance=distance, max_tilt_deg=max_tilt_deg, seed=seed
    )
    rng = np.random.default_rng([seed, 1])
    images = np.stack(
        [render_chessboard(board, cam, p, exposure=exposure, noise=noise, rng=rng) for p in poses]
    )
    corners = np.stack([_corner_pixels(cam, board, p) for p in poses])
    return ChessboardViews(images, corners, poses, cam, board)


@dataclass(frozen=True, eq=False)
class StereoChessboardViews:
    """The same board poses seen by both cameras of a rig.

    Attributes:
        left, right: per-camera views (``right.poses`` = ``rig.left_to_right @ left.poses``).
        rig: the rig (left camera at the identity pose).
    """

    left: ChessboardViews
    right: ChessboardViews
    rig: StereoRig


def default_stereo_rig(width: int = 640, height: int = 480) -> StereoRig:
    """A calibration rig: baseline 0.12 m, toe-in 3 deg, slightly different intrinsics and
    distortion per camera; left camera at the identity pose."""
    left = default_calibration_camera(width, height).replace(name="left")
    right = intrinsics(
        width,
        height,
        fx=1.01 * width,
        fy=1.012 * width,
        cx=0.5 * width - 0.01 * width,
        cy=0.5 * height + 0.01 * height,
        dist=(-0.10, 0.03, -5e-4, 6e-4, 0.0),
        name="right",
    )
    return stereo_rig(left, baseline=0.12, toe_in_deg=3.0, right=right)


def stereo_chessboard_views(
    rig: StereoRig | None = None,
    *,
    board: Chessboard = Chessboard(),
    n_views: int = 12,
    distance: tuple[float, float] | None = None,
    max_tilt_deg: float = 35.0,
    exposure: tuple[float, float] = (1.0, 0.9),
    noise: float = 1.0,
    seed: int = 0,
) -> StereoChessboardViews:
    """Render ``n_views`` board poses seen by both cameras of ``rig`` (stereo calibration).

    The rig is re-posed so that its left camera sits at the identity; poses are left-camera
    relative and place the whole board inside both images. ``exposure`` per camera.
    """
    base = default_stereo_rig() if rig is None else rig
    left0 = base.left.replace(R=np.eye(3), t=np.zeros(3))
    rig0 = base.moved(left0)
    rel = rig0.left_to_right
    poses = chessboard_poses(
        board,
        (left0, rig0.right),
        n_views=n_views,
        distance=distance,
        max_tilt_deg=max_tilt_deg,
        relative=(rel,),
        seed=seed,
    )
    rng = np.random.default_rng([seed, 2])
    right0 = rig0.right.replace(R=np.eye(3), t=np.zeros(3))
    views: list[ChessboardViews] = []
    for cam, side_poses, gain in (
        (left0, poses, exposure[0]),
        (right0, tuple(rel @ p for p in poses), exposure[1]),
    ):
        images = np.stack(
            [
                render_chessboard(board, cam, p, exposure=gain, noise=noise, rng=rng)
                for p in side_poses
            ]
        )
        corners = np.stack([_corner_pixels(cam, board, p) for p in side_poses])
        views.append(ChessboardViews(images, corners, side_poses, cam, board))
    return StereoChessboardViews(views[0], views[1], rig0)
