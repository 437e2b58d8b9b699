"""Calibration boards and their detection in images: chessboards and circle grids (OpenCV).

A :class:`CalibrationBoard` is a planar target: a chessboard (``pattern`` = inner corners
``(cols, rows)``, OpenCV's ``patternSize``), a symmetric circle grid (``pattern`` = circles per
row and per column) or an asymmetric circle grid (OpenCV's layout). ``square`` is the side of a
chessboard square or the centre spacing of the circles, in metres (any length unit works; the
calibrated translations come out in it).

Detection (:func:`detect_pattern`) is OpenCV's: ``findChessboardCorners`` followed by
``cornerSubPix`` (the "classic" detector), ``findChessboardCornersSB`` (the sector-based one) or
``findCirclesGrid``. Two things are ours, because OpenCV leaves them to the caller:

- The ``cornerSubPix`` window adapts to each view: its half-size is 0.4 x the smallest distance
  between neighbouring corners, at most 11 px (OpenCV's samples use a fixed 11). A fixed 11 px
  window reaches over the neighbouring corners of small or oblique boards and biases them: on
  OpenCV's own ``left02.jpg`` (corner spacing 22 px) it gives a per-view RMS of 1.2 px against
  0.17 px with the adaptive window.
- The point order is made canonical (:func:`canonical_grid_order`): of the orderings that map
  the grid onto itself (180 deg turns, mirror images, and 90 deg turns for square patterns),
  the one whose rows run most nearly to the right and whose columns run most nearly downwards
  in the image is kept. The detectors may start from any corner of the grid; a stereo pair
  needs both cameras to number the board alike, which this ordering gives for cameras that
  stand roughly upright side by side. A mirrored numbering is the same planar board seen from
  its back, so calibration is unaffected. Asymmetric circle grids keep OpenCV's order.

Images are read with ``cv2.imdecode`` from the file's bytes (so any path works) as 8-bit grey.
"""

from __future__ import annotations

import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from meshwright.core.checks import check_positive, frozen
from meshwright.core.errors import FormatError, ValidationError
from meshwright.core.progress import track
from meshwright.io._files import read_bytes

BOARD_KINDS = ("chessboard", "circles", "acircles")
"""Board kinds: chessboard, symmetric circle grid, asymmetric circle grid."""

DETECTORS = ("auto", "classic", "sb")
"""Chessboard detectors: ``classic`` (findChessboardCorners + cornerSubPix), ``sb``
(findChessboardCornersSB), ``auto`` (classic, then sb where classic fails)."""

SUBPIX_MAX_HALF_WINDOW = 9
"""Largest ``cornerSubPix`` half-window, px (OpenCV's samples use a fixed 11)."""

SUBPIX_WINDOW_FRACTION = 0.4
"""Adaptive ``cornerSubPix`` half-window as a fraction of the smallest corner spacing."""

_SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-3)
_CLASSIC_FLAGS = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
_SB_FLAGS = cv2.CALIB_CB_NORMALIZE_IMAGE
_PATTERN_RE = re.compile(r"^\s*(\d+)\s*[xX×,]\s*(\d+)\s*$")


def parse_pattern(text: Any) -> tuple[int, int]:
    """Parse a pattern size such as ``"9x6"`` (or a ``(9, 6)`` pair) into ``(cols, rows)``.

    Raises:
        ValidationError: anything but two integers >= 2 written ``COLSxROWS``.

    Example:
        >>> parse_pattern("9x6")
        (9, 6)
    """
    if isinstance(text, str):
        match = _PATTERN_RE.match(text)
        if match is None:
            raise ValidationError(
                f"`pattern` must be written COLSxROWS, e.g. '9x6' (inner corners of a "
                f"chessboard, circles of a grid), got {text!r}"
            )
        cols, rows = int(match.group(1)), int(match.group(2))
    else:
        try:
            a, b = text
        except (TypeError, ValueError):
            raise ValidationError(
                f"`pattern` must be (cols, rows) or 'COLSxROWS', got {text!r}"
            ) from None
        if isinstance(a, bool) or isinstance(b, bool):
            raise ValidationError(f"`pattern` must hold integers, got {text!r}")
        try:
            if float(a) != int(a) or float(b) != int(b):
                raise ValueError
            cols, rows = int(a), int(b)
        except (TypeError, ValueError, OverflowError):
            raise ValidationError(f"`pattern` must hold integers, got {text!r}") from None
    if cols < 2 or rows < 2:
        raise ValidationError(
            f"`pattern` needs >= 2 points each way (cols x rows), got {cols}x{rows}"
        )
    return cols, rows


@dataclass(frozen=True)
class CalibrationBoard:
    """A planar calibration target.

    Attributes:
        pattern: (cols, rows): inner corners of a chessboard (OpenCV's ``patternSize``, so a
            board of 10 x 7 squares is (9, 6)), or circles per row and per column of a grid.
        square: chessboard square side, or circle centre spacing, in metres (or the unit the
            results should use). For asymmetric grids: OpenCV's ``squareSize``, the spacing of
            neighbouring rows (half the spacing of circles in one row).
        kind: ``"chessboard"``, ``"circles"`` (symmetric grid) or ``"acircles"`` (asymmetric).

    Example:
        >>> CalibrationBoard((9, 6), 0.025).object_points()[:2].tolist()
        [[0.0, 0.0, 0.0], [0.025, 0.0, 0.0]]
    """

    pattern: tuple[int, int] = (9, 6)
    square: float = 0.025
    kind: str = "chessboard"

    def __post_init__(self) -> None:
        object.__setattr__(self, "pattern", parse_pattern(self.pattern))
        object.__setattr__(self, "square", check_positive(self.square, "square"))
        if self.kind not in BOARD_KINDS:
            raise ValidationError(
                f"`board` must be one of {', '.join(BOARD_KINDS)}, got {self.kind!r}"
            )

    @property
    def n_points(self) -> int:
        """Number of corners or circles."""
        return self.pattern[0] * self.pattern[1]

    @property
    def is_square_grid(self) -> bool:
        """Whether the grid maps onto itself under 90 deg turns (cols == rows)."""
        return self.pattern[0] == self.pattern[1]

    def object_points(self) -> np.ndarray:
        """(cols * rows, 3) float64 board-frame points (z = 0), row by row, in ``square`` units.

        Chessboards and symmetric grids: point (i, j) (column i, row j) at
        ``(i * square, j * square, 0)``. Asymmetric grids follow OpenCV's sample:
        ``((2 i + j % 2) * square, j * square, 0)``.
        """
        cols, rows = self.pattern
        j, i = np.mgrid[0:rows, 0:cols]
        x = (2 * i + j % 2) if self.kind == "acircles" else i
        pts = np.column_stack([x.ravel(), j.ravel(), np.zeros(i.size)]) * self.square
        return frozen(pts.astype(np.float64))

    def describe(self) -> str:
        """Short text such as ``chessboard 9x6, 0.025 m``."""
        return f"{self.kind} {self.pattern[0]}x{self.pattern[1]}, {self.square:g} m"


@dataclass(frozen=True, eq=False)
class PatternDetection:
    """The board found (or not) in one image.

    Attributes:
        name: image name (file name, or ``view<i>`` for arrays).
        image_size: (width, height) in pixels.
        points: (n, 2) float64 pixel positions of the corners / circle centres in the order of
            ``board.object_points()``, or None where the board was not found.
        detector: what found them (``classic``, ``sb``, ``circles``, ``circles-clustering``)
            or None.
        subpix_window: ``cornerSubPix`` half-window used, px (classic detector only).
        reason: why the board was not found (None when found).
    """

    name: str
    image_size: tuple[int, int]
    points: np.ndarray | None
    detector: str | None = None
    subpix_window: int | None = None
    reason: str | None = None

    def __post_init__(self) -> None:
        if self.points is not None:
            object.__setattr__(
                self, "points", frozen(np.asarray(self.points, dtype=np.float64).reshape(-1, 2))
            )

    @property
    def found(self) -> bool:
        return self.points is not None


def read_gray_image(path: str | os.PathLike[str]) -> np.ndarray:
    """Read an image file as (h, w) uint8 grey.

    Raises:
        FormatError: missing, unreadable, or not an image OpenCV can decode.
    """
    data = read_bytes(Path(path))
    buf = np.frombuffer(data, dtype=np.uint8)
    image = cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE) if buf.size else None
    if image is None or image.size == 0:
        raise FormatError(
            "is not an image OpenCV can decode (expected PNG, JPEG, TIFF, BMP, ...)", path=path
        )
    return np.asarray(image)


def as_gray(image: Any, name: str = "image") -> np.ndarray:
    """An image array as contiguous (h, w) uint8 grey: (h, w), (h, w, 1), (h, w, 3) RGB or
    (h, w, 4) RGBA; other integer or float dtypes must already lie in [0, 255]."""
    arr = np.asarray(image)
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[:, :, 0]
    if arr.ndim not in (2, 3) or (arr.ndim == 3 and arr.shape[2] not in (3, 4)):
        raise ValidationError(
            f"`{name}` must be an (h, w) grey or (h, w, 3) colour image, got shape {arr.shape}"
        )
    if min(arr.shape[:2]) < 8:
        raise ValidationError(f"`{name}` is too small for a board: {arr.shape[:2]} px")
    if arr.dtype != np.uint8:
        if not np.issubdtype(arr.dtype, np.number) or np.issubdtype(arr.dtype, np.complexfloating):
            raise ValidationError(f"`{name}` must be a numeric image, got dtype {arr.dtype}")
        if not np.all(np.isfinite(arr)):
            raise ValidationError(f"`{name}` contains NaN or inf")
        lo, hi = float(arr.min()), float(arr.max())
        if lo < 0 or hi > 255:
            raise ValidationError(
                f"`{name}` of dtype {arr.dtype} must lie in [0, 255], got [{lo}, {hi}]"
            )
        arr = np.round(arr).astype(np.uint8)
    if arr.ndim == 3:
        code = cv2.COLOR_RGB2GRAY if arr.shape[2] == 3 else cv2.COLOR_RGBA2GRAY
        arr = cv2.cvtColor(np.ascontiguousarray(arr), code)
    return np.ascontiguousarray(arr)


def grid_symmetries(pattern: tuple[int, int]) -> tuple[np.ndarray, ...]:
    """The renumberings of a (cols, rows) grid that map its point lattice onto itself.

    Returns:
        index permutations, (cols * rows,) int64 each, identity first: ``points[perm]``
        renumbers points given row by row. Four for a rectangular grid (identity, mirror of
        the rows, mirror of the columns, 180 deg turn), eight for a square one (also the
        transposes: 90 deg turns and diagonal mirrors).
    """
    cols, rows = pattern
    index = np.arange(cols * rows, dtype=np.int64).reshape(rows, cols)
    out = []
    for g in (index, index.T) if cols == rows else (index,):
        for flip_rows in (False, True):
            for flip_cols in (False, True):
                h = g[::-1] if flip_rows else g
                out.append(np.ascontiguousarray((h[:, ::-1] if flip_cols else h).ravel()))
    return tuple(out)


def canonical_grid_order(points: Any, pattern: tuple[int, int]) -> np.ndarray:
    """Reorder detected grid points so that rows run rightwards and columns downwards.

    Args:
        points: (cols * rows, 2) pixel positions, row by row (as OpenCV returns them).
        pattern: (cols, rows).

    Returns:
        (cols * rows, 2) float64: the same points, renumbered by the symmetry of the grid
        (see :func:`grid_symmetries`) whose row direction (first to last point of each row)
        has the largest x and whose column direction the largest y component, both as unit
        vectors of the sums over the grid. For a board turned near 90 deg in a rectangular
        grid this choice is unstable; stereo calibration re-checks it per pair.
    """
    cols, rows = pattern
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(pts) != cols * rows:
        raise ValidationError(f"`points` must hold {cols * rows} points, got {len(pts)}")
    best, best_score = pts, -np.inf
    for perm in grid_symmetries(pattern):
        cand = pts[perm]
        grid = cand.reshape(rows, cols, 2)
        a = (grid[:, -1] - grid[:, 0]).sum(axis=0)
        b = (grid[-1, :] - grid[0, :]).sum(axis=0)
        score = a[0] / (np.linalg.norm(a) + 1e-300) + b[1] / (np.linalg.norm(b) + 1e-300)
        if score > best_score + 1e-12:
            best, best_score = cand, score
    return np.ascontiguousarray(best)


def _min_spacing(points: np.ndarray, pattern: tuple[int, int]) -> float:
    cols, rows = pattern
    g = points.reshape(rows, cols, 2)
    dx = np.linalg.norm(np.diff(g, axis=1), axis=2).min()
    dy = np.linalg.norm(np.diff(g, axis=0), axis=2).min()
    return float(min(dx, dy))


def _classic(
    gray: np.ndarray, pattern: tuple[int, int], subpix_window: int | None
) -> tuple[np.ndarray | None, int | None]:
    ok, corners = cv2.findChessboardCorners(gray, pattern, flags=_CLASSIC_FLAGS)
    if not ok or corners is None:
        return None, None
    corners = corners.reshape(-1, 1, 2).astype(np.float32)
    if subpix_window is None:
        spacing = _min_spacing(corners.reshape(-1, 2).astype(np.float64), pattern)
        half = int(np.clip(np.floor(SUBPIX_WINDOW_FRACTION * spacing), 2, SUBPIX_MAX_HALF_WINDOW))
    else:
        half = int(subpix_window)
    refined = cv2.cornerSubPix(gray, corners, (half, half), (-1, -1), _SUBPIX_CRITERIA)
    return refined.reshape(-1, 2).astype(np.float64), half


def _sb(gray: np.ndarray, pattern: tuple[int, int]) -> np.ndarray | None:
    ok, corners = cv2.findChessboardCornersSB(gray, pattern, flags=_SB_FLAGS)
    if not ok or corners is None:
        return None
    return np.asarray(corners, dtype=np.float64).reshape(-1, 2)


def _circles(gray: np.ndarray, board: CalibrationBoard) -> tuple[np.ndarray | None, str | None]:
    grid_flag = cv2.CALIB_CB_ASYMMETRIC_GRID if board.kind == "acircles" else 0
    grid_flag = grid_flag or cv2.CALIB_CB_SYMMETRIC_GRID
    ok, centers = cv2.findCirclesGrid(gray, board.pattern, flags=grid_flag)
    if ok and centers is not None:
        return np.asarray(centers, dtype=np.float64).reshape(-1, 2), "circles"
    # Large circles (big images, a board close to the camera) exceed the default blob area
    # limit of 5000 px; retry with a detector sized to the image, then with clustering.
    params = cv2.SimpleBlobDetector.Params()
    params.maxArea = float(gray.shape[0] * gray.shape[1]) / max(4 * board.n_points, 1)
    params.minArea = 10.0
    detector = cv2.SimpleBlobDetector.create(params)
    for flags, label in (
        (grid_flag, "circles"),
        (grid_flag | cv2.CALIB_CB_CLUSTERING, "circles-clustering"),
    ):
        ok, centers = cv2.findCirclesGrid(gray, board.pattern, flags=flags, blobDetector=detector)
        if ok and centers is not None:
            return np.asarray(centers, dtype=np.float64).reshape(-1, 2), label
    return None, None


def detect_pattern(
    image: Any,
    board: CalibrationBoard,
    *,
    name: str = "image",
    detector: str = "auto",
    subpix_window: int | None = None,
) -> PatternDetection:
    """Find ``board`` in one image, to subpixel precision.

    Args:
        image: (h, w) grey or (h, w, 3) RGB image, uint8 (see :func:`as_gray`).
        board: the board.
        name: the image's name in results and messages.
        detector: chessboards only: ``auto`` (classic, then sb), ``classic`` or ``sb``.
        subpix_window: fixed ``cornerSubPix`` half-window in px (classic detector); None
            adapts it to the corner spacing (see the module docstring).

    Returns:
        PatternDetection; ``points`` is None and ``reason`` says why when the board is not
        found.
    """
    if detector not in DETECTORS:
        raise ValidationError(f"`detector` must be one of {', '.join(DETECTORS)}, got {detector!r}")
    if subpix_window is not None and (
        isinstance(subpix_window, bool) or not isinstance(subpix_window, int) or subpix_window < 1
    ):
        raise ValidationError(
            f"`subpix_window` must be an integer >= 1 (px), got {subpix_window!r}"
        )
    gray = as_gray(image, name)
    size = (int(gray.shape[1]), int(gray.shape[0]))
    points: np.ndarray | None = None
    used: str | None = None
    half: int | None = None
    if board.kind == "chessboard":
        if detector in ("auto", "classic"):
            points, half = _classic(gray, board.pattern, subpix_window)
            used = "classic" if points is not None else None
        if points is None and detector in ("auto", "sb"):
            points, half = _sb(gray, board.pattern), None
            used = "sb" if points is not None else None
    else:
        points, used = _circles(gray, board)
    if points is None or not np.all(np.isfinite(points)):
        what = "inner corners" if board.kind == "chessboard" else "circles"
        reason = (
            f"{board.kind} {board.pattern[0]}x{board.pattern[1]} ({what}) not found"
            if points is None
            else "detector returned non-finite points"
        )
        return PatternDetection(name, size, None, reason=reason)
    if board.kind != "acircles":
        points = canonical_grid_order(points, board.pattern)
    return PatternDetection(name, size, points, detector=used, subpix_window=half)


def _image_name(item: Any, index: int) -> str:
    if isinstance(item, str | os.PathLike):
        return Path(item).name
    return f"view{index}"


def detect_patterns(
    images: Sequence[Any],
    board: CalibrationBoard,
    *,
    names: Sequence[str] | None = None,
    detector: str = "auto",
    subpix_window: int | None = None,
    description: str = "finding the board",
) -> tuple[PatternDetection, ...]:
    """Find ``board`` in each of ``images`` (paths or arrays), in order, with a progress bar.

    Args:
        images: image files (str / PathLike) or arrays as for :func:`detect_pattern`.
        board: the board.
        names: one name per image; default: the file names, or ``view<i>`` for arrays.
        detector, subpix_window: see :func:`detect_pattern`.
        description: the progress bar's label.

    Returns:
        one PatternDetection per image (found or not, with the reason).

    Raises:
        FormatError: an image file is missing or cannot be decoded (naming it).
        ValidationError: no images, names of the wrong count, a bad array.
    """
    if isinstance(images, str | os.PathLike):
        raise ValidationError("`images` must be a sequence of image files or arrays, not one path")
    if isinstance(images, np.ndarray) and images.ndim not in (3, 4):
        raise ValidationError(
            f"`images` as an array must be an (n, h, w[, c]) stack, got shape {images.shape}"
        )
    items = list(images)
    if not items:
        raise ValidationError("`images` is empty: give at least one image")
    if names is None:
        labels = [_image_name(item, i) for i, item in enumerate(items)]
        if len(set(labels)) != len(labels):  # the same file name in different folders
            labels = [
                str(item) if isinstance(item, str | os.PathLike) else lab
                for item, lab in zip(items, labels, strict=True)
            ]
    else:
        labels = [str(n) for n in names]
        if len(labels) != len(items):
            raise ValidationError(f"`names` has {len(labels)} entries for {len(items)} images")
    out = []
    for item, label in track(list(zip(items, labels, strict=True)), description):
        image = read_gray_image(item) if isinstance(item, str | os.PathLike) else item
        out.append(
            detect_pattern(image, board, name=label, detector=detector, subpix_window=subpix_window)
        )
    return tuple(out)
