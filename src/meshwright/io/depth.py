"""Depth images and RGB-D frames (OpenCV decodes and encodes the images).

Depth images are single-channel 16-bit PNG / PGM / TIFF. Encodings (``encoding=``):

- ``"linear"`` (default): depth = value / ``depth_scale`` metres; 0 = no measurement.
  Redwood / Open3D / most Kinect data: ``depth_scale=1000`` (mm); TUM RGB-D: 5000.
- ``"sun"``: SUN RGB-D, whose toolbox stores the millimetre value rotated left by 3 bits;
  depth = ``(v >> 3 | v << 13) / depth_scale`` (the toolbox then caps at 8 m; not done here).
- ``"nyu"``: NYU Depth v2 raw Kinect frames: the PGM holds little-endian raw disparity
  ``d`` (although PGM is big-endian) with 2047 = no reading; depth = 351.3 / (1092.5 - d) m
  (the constants of Open3D's ``CreateFromNYUFormat``); ``depth_scale`` is not used.

An RGB-D frame pairs a colour image with a depth image of the same size (a registered pair:
sizes that differ are refused rather than resized). ``read_rgbd_sequence`` reads the Redwood
layout: ``color/``, ``depth/``, an Open3D ``PinholeCameraIntrinsic`` JSON, optional
``rgbd.match`` pairing and ``trajectory.log`` camera-to-world poses.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Literal

import numpy as np

from meshwright.core.atomic import write_bytes_atomic
from meshwright.core.camera import Camera
from meshwright.core.checks import check_array, check_positive
from meshwright.core.errors import FormatError, ValidationError
from meshwright.core.frames import RGBDFrame, Trajectory

DepthEncoding = Literal["linear", "sun", "nyu"]
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".ppm", ".pgm", ".bmp", ".tif", ".tiff")
DEPTH_WRITE_SUFFIXES = (".png", ".pgm", ".tif", ".tiff")
NYU_NO_READING = 2047


def _decode(path: str | os.PathLike[str]) -> np.ndarray:
    """Decode an image file with OpenCV (``IMREAD_UNCHANGED``); FormatError if it cannot."""
    import cv2

    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise FormatError(f"cannot read the image: {exc.strerror or exc}", path=path) from None
    if not data:
        raise FormatError("is empty, not an image", path=path)
    try:
        image = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    except cv2.error as exc:
        raise FormatError(f"cannot decode the image: {exc}", path=path) from None
    if image is None or image.size == 0:
        raise FormatError("is not a readable image (corrupt or unknown format)", path=path)
    return np.asarray(image)


def read_depth_image(
    path: str | os.PathLike[str],
    *,
    depth_scale: float = 1000.0,
    encoding: DepthEncoding = "linear",
) -> np.ndarray:
    """Read a 16-bit depth image as metres.

    Args:
        path: 16-bit single-channel PNG, PGM or TIFF.
        depth_scale: stored units per metre for the ``"linear"`` and ``"sun"`` encodings
            (1000 = millimetres, 5000 = TUM).
        encoding: ``"linear"``, ``"sun"`` or ``"nyu"`` (see the module docstring).

    Returns:
        (h, w) float64 depth in metres; 0.0 where there is no measurement.

    Raises:
        FormatError: not an image, an 8-bit or colour image (a 16-bit depth image is
            expected), or a floating-point image.
    """
    scale = check_positive(depth_scale, "depth_scale")
    if encoding not in ("linear", "sun", "nyu"):
        raise ValidationError(f"`encoding` must be 'linear', 'sun' or 'nyu', got {encoding!r}")
    image = _decode(path)
    if image.ndim == 3 and image.shape[2] > 1:
        raise FormatError(
            f"is a {image.shape[2]}-channel (colour) image; a single-channel 16-bit depth image "
            "is expected (is this the colour image of the pair?)",
            path=path,
        )
    image = image.reshape(image.shape[0], image.shape[1])
    if image.dtype == np.uint8:
        raise FormatError(
            "is an 8-bit image; a 16-bit depth image is expected (8-bit depth pictures are "
            "visualisations without metric values)",
            path=path,
        )
    if image.dtype != np.uint16:
        raise FormatError(
            f"holds {image.dtype} pixels; a 16-bit unsigned depth image is expected", path=path
        )
    if encoding == "nyu":
        raw = image.byteswap().astype(np.float64)
        with np.errstate(divide="ignore"):
            depth = 351.3 / (1092.5 - raw)
        depth[(raw >= NYU_NO_READING) | (raw >= 1092.5) | ~np.isfinite(depth)] = 0.0
        return depth
    if encoding == "sun":
        image = (image >> 3) | (image << 13)
    return image.astype(np.float64) / scale


def write_depth_image(
    depth: Any, path: str | os.PathLike[str], *, depth_scale: float = 1000.0
) -> None:
    """Write metres as a 16-bit depth image (value = round(depth * depth_scale)), atomically.

    Args:
        depth: (h, w) float depth in metres; 0 or NaN = no measurement (written as 0).
        path: target ``.png`` (default choice), ``.pgm`` or ``.tif``.
        depth_scale: stored units per metre (1000 = millimetres).

    Raises:
        ValidationError: wrong shape, negative or infinite depth, or depths that do not fit
            16 bits at this scale (lower ``depth_scale``).
    """
    import cv2

    scale = check_positive(depth_scale, "depth_scale")
    d = np.array(check_array(depth, "depth", shape=(None, None), dtype=np.float64, finite=False))
    if d.size == 0:
        raise ValidationError(f"`depth` must be a non-empty (h, w) image, got shape {d.shape}")
    if np.isinf(d).any():
        raise ValidationError(f"`depth` holds {int(np.isinf(d).sum())} infinite values")
    d[np.isnan(d)] = 0.0
    if d.min() < 0:
        raise ValidationError(f"`depth` must be >= 0 metres, got minimum {d.min():g}")
    scaled = np.round(d * scale)
    if scaled.max() > 65535:
        raise ValidationError(
            f"depth up to {d.max():g} m times depth_scale {scale:g} exceeds 65535, the 16-bit "
            f"limit; use depth_scale <= {65535 / d.max():g}"
        )
    suffix = Path(path).suffix.lower()
    if suffix not in DEPTH_WRITE_SUFFIXES:
        raise ValidationError(
            f"depth images are written as {', '.join(DEPTH_WRITE_SUFFIXES)}, not {suffix!r}"
        )
    ok, buf = cv2.imencode(suffix, scaled.astype(np.uint16))
    if not ok:
        raise FormatError("OpenCV could not encode the depth image", path=path)
    write_bytes_atomic(path, buf.tobytes())


def read_color_image(path: str | os.PathLike[str]) -> np.ndarray:
    """Read a colour image as (h, w, 3) uint8 RGB (grey is replicated, alpha dropped,
    16-bit reduced with ``>> 8``)."""
    image = _decode(path)
    import cv2

    if image.dtype == np.uint16:
        image = (image >> 8).astype(np.uint8)
    if image.dtype != np.uint8:
        raise FormatError(f"holds {image.dtype} pixels; expected an 8-bit colour image", path=path)
    if image.ndim == 2 or image.shape[2] == 1:
        return np.repeat(image.reshape(image.shape[0], image.shape[1], 1), 3, axis=2)
    if image.shape[2] == 4:
        return np.asarray(cv2.cvtColor(image, cv2.COLOR_BGRA2RGB))
    if image.shape[2] == 3:
        return np.asarray(cv2.cvtColor(image, cv2.COLOR_BGR2RGB))
    raise FormatError(f"has {image.shape[2]} channels; expected 1, 3 or 4", path=path)


def read_rgbd_frame(
    color_path: str | os.PathLike[str] | None,
    depth_path: str | os.PathLike[str],
    camera: Camera,
    *,
    depth_scale: float = 1000.0,
    encoding: DepthEncoding = "linear",
    timestamp: float | None = None,
    name: str | None = None,
) -> RGBDFrame:
    """Read a registered colour + depth pair.

    Args:
        color_path: the colour image, or None for a depth-only frame.
        depth_path: the 16-bit depth image.
        camera: intrinsics of the pair (its size must match the images) and pose.
        depth_scale, encoding: as in :func:`read_depth_image`.
        timestamp: capture time in seconds, or None.
        name: frame name; default the depth file's stem.

    Returns:
        RGBDFrame: depth (h, w) float64 metres, color (h, w, 3) uint8 or None, ``camera``.

    Raises:
        FormatError: unreadable images, colour and depth of different sizes (not a
            registered pair), or images whose size differs from ``camera``.
    """
    if not isinstance(camera, Camera):
        raise ValidationError(f"`camera` must be a Camera, got {type(camera).__name__}")
    depth = read_depth_image(depth_path, depth_scale=depth_scale, encoding=encoding)
    color = None
    if color_path is not None:
        color = read_color_image(color_path)
        if color.shape[:2] != depth.shape:
            raise FormatError(
                f"colour image is {color.shape[1]}x{color.shape[0]} but the depth image "
                f"{depth_path} is {depth.shape[1]}x{depth.shape[0]}: the pair is not registered "
                "(register or resize one of them first)",
                path=color_path,
            )
    if (camera.width, camera.height) != (depth.shape[1], depth.shape[0]):
        raise FormatError(
            f"depth image is {depth.shape[1]}x{depth.shape[0]} but the camera is "
            f"{camera.width}x{camera.height} (use camera.scaled() for a resized image)",
            path=depth_path,
        )
    return RGBDFrame(
        depth, color, camera, timestamp, Path(depth_path).stem if name is None else name
    )


def read_open3d_intrinsic(path: str | os.PathLike[str]) -> Camera:
    """Read an Open3D ``PinholeCameraIntrinsic`` JSON (width, height, column-major 3x3
    ``intrinsic_matrix``) as a Camera at the origin."""
    try:
        d = json.loads(Path(path).read_text(encoding="utf-8"))
        m = np.asarray(d["intrinsic_matrix"], dtype=np.float64)
        if m.shape != (9,):
            raise FormatError(
                f"`intrinsic_matrix` must hold 9 numbers, got shape {m.shape}", path=path
            )
        return Camera(int(d["width"]), int(d["height"]), m.reshape(3, 3).T, name=Path(path).stem)
    except OSError as exc:
        raise FormatError(f"cannot read the file: {exc.strerror or exc}", path=path) from None
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as exc:
        raise FormatError(f"is not valid JSON: {exc}", path=path) from None
    except KeyError as exc:
        raise FormatError(f"camera intrinsic JSON lacks the field {exc}", path=path) from None
    except (TypeError, ValueError, OverflowError) as exc:
        raise FormatError(f"camera intrinsic JSON is malformed: {exc}", path=path) from None


def _images(folder: Path) -> dict[str, Path]:
    if not folder.is_dir():
        return {}
    return {p.stem: p for p in sorted(folder.iterdir()) if p.suffix.lower() in IMAGE_SUFFIXES}


def _pairs(root: Path) -> list[tuple[Path | None, Path]]:
    match = root / "rgbd.match"
    if match.is_file():
        pairs: list[tuple[Path | None, Path]] = []
        for k, line in enumerate(match.read_text(encoding="utf-8", errors="replace").splitlines()):
            parts = line.split()
            if not parts:
                continue
            if len(parts) != 2:
                raise FormatError(
                    f"line {k + 1} must be 'depth/NAME color/NAME', got {line[:60]!r}", path=match
                )
            pairs.append((root / parts[1], root / parts[0]))
        return pairs
    colors, depths = _images(root / "color"), _images(root / "depth")
    if not depths:
        raise FormatError("holds no depth/ folder with images (Redwood layout expected)", path=root)
    return [(colors.get(stem), path) for stem, path in depths.items()]


def read_rgbd_sequence(
    folder: str | os.PathLike[str],
    *,
    depth_scale: float = 1000.0,
    camera: Camera | None = None,
    trajectory: Trajectory | str | os.PathLike[str] | None = None,
) -> list[RGBDFrame]:
    """Read a Redwood-layout RGB-D sequence.

    Layout: ``color/`` and ``depth/`` images paired by ``rgbd.match`` (``depth/X color/Y``
    lines) or, without it, by file stem; intrinsics from the folder's Open3D
    ``PinholeCameraIntrinsic`` JSON (``camera_*.json`` first); poses from ``trajectory.log``
    (Redwood camera-to-world, frame k = the k-th pair) when present.

    Args:
        folder: the sequence folder.
        depth_scale: stored depth units per metre (Redwood: 1000).
        camera: intrinsics to use instead of the folder's JSON.
        trajectory: a Trajectory or a ``.log`` path instead of ``trajectory.log``.

    Returns:
        list of RGBDFrame in pairing order, each with its posed camera (identity pose when
        there is no trajectory), name = depth file stem.

    Raises:
        FormatError: missing folders or intrinsics, a frame without a pose, unreadable images.
    """
    from meshwright.io.trajectory import read_redwood_log

    root = Path(folder)
    if not root.is_dir():
        raise FormatError("is not a folder", path=root)
    if camera is None:
        candidates = sorted(root.glob("camera*.json")) + sorted(root.glob("*intrinsic*.json"))
        if not candidates:
            raise FormatError(
                "holds no camera intrinsic JSON (camera_*.json); pass `camera=`", path=root
            )
        camera = read_open3d_intrinsic(candidates[0])
    if trajectory is None and (root / "trajectory.log").is_file():
        trajectory = root / "trajectory.log"
    if trajectory is not None and not isinstance(trajectory, Trajectory):
        trajectory = read_redwood_log(trajectory)
    frames = []
    for k, (color_path, depth_path) in enumerate(_pairs(root)):
        cam = camera
        if trajectory is not None:
            if k not in set(np.asarray(trajectory.frame_ids).tolist()):
                raise FormatError(
                    f"the trajectory has no pose for frame {k} ({depth_path.name}); it holds "
                    f"{len(trajectory)} poses",
                    path=root,
                )
            cam = trajectory.camera_for(k, camera)
        cam = cam.replace(name=depth_path.stem)
        frames.append(read_rgbd_frame(color_path, depth_path, cam, depth_scale=depth_scale))
    return frames
