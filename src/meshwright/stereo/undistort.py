"""Lens distortion compensation (seed 003 b): undistort images and pixel points.

Seed 003's distortion model (eq. 2-3) is OpenCV's Brown model, which
:mod:`meshwright.core.camera` implements with ``k3`` added::

    x_d = x (1 + k1 r² + k2 r⁴ + k3 r⁶) + 2 p1 x y + p2 (r² + 2 x²)
    y_d = y (1 + k1 r² + k2 r⁴ + k3 r⁶) + 2 p2 x y + p1 (r² + 2 y²)

on normalised coordinates. As the seed says, an image is undistorted by the inverse mapping:
for every pixel of the undistorted image, its distorted source position is computed (the
forward model above, exact) and the source image interpolated there (OpenCV's
``initUndistortRectifyMap`` + ``remap``). Points go the other way and need the inverse of
the model: the Newton iteration of :mod:`meshwright.core.camera` (to ~1e-12 px; OpenCV's
``undistortPoints`` stops near 1e-3 px for strong distortion).

The undistorted image belongs to a distortion-free camera (:func:`undistorted_camera`): the
same ``K`` (``new_k="same"``), or OpenCV's optimal new ``K`` (``getOptimalNewCameraMatrix``)
with ``alpha`` between 0 (only valid pixels) and 1 (every source pixel kept).
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np

from meshwright.core.camera import Camera, distort_normalized
from meshwright.core.checks import check_array
from meshwright.core.errors import ValidationError
from meshwright.stereo.rectify import INTERPOLATIONS, check_image, image_size_of

NEW_K = ("same", "optimal")


def _check_camera(camera: Any, name: str = "camera") -> Camera:
    if not isinstance(camera, Camera):
        raise ValidationError(f"`{name}` must be a Camera, got {type(camera).__name__}")
    return camera


def undistorted_camera(camera: Camera, *, new_k: str = "same", alpha: float = 0.0) -> Camera:
    """The distortion-free camera of the undistorted image (same size and pose).

    Args:
        camera: the real camera (with distortion).
        new_k: ``same`` keeps ``camera.K``; ``optimal`` takes OpenCV's
            ``getOptimalNewCameraMatrix`` for ``alpha``.
        alpha: with ``optimal``: 0 keeps only valid pixels (zoom in), 1 keeps all source
            pixels (black borders).

    Returns:
        Camera with ``dist = 0``, the new ``K`` (px), the same pose and size.
    """
    cam = _check_camera(camera)
    if new_k not in NEW_K:
        raise ValidationError(f"`new_k` must be one of {', '.join(NEW_K)}, got {new_k!r}")
    if new_k == "same":
        return cam.replace(dist=np.zeros(5))
    a = float(alpha)
    if not 0.0 <= a <= 1.0:
        raise ValidationError(f"`alpha` must be in [0, 1], got {alpha!r}")
    size = (cam.width, cam.height)
    K, _ = cv2.getOptimalNewCameraMatrix(np.array(cam.K), np.array(cam.dist), size, a, size)
    K = np.asarray(K, dtype=np.float64)
    K[1, 0] = K[2, 0] = K[2, 1] = 0.0
    K[2, 2] = 1.0
    return cam.replace(K=K, dist=np.zeros(5))


def undistort_image(
    image: Any,
    camera: Camera,
    *,
    new_camera: Camera | None = None,
    interpolation: str = "linear",
) -> np.ndarray:
    """Remove lens distortion from an image (inverse mapping plus interpolation).

    Args:
        image: (h, w) grey or (h, w, 3) RGB uint8, taken by ``camera`` (same size).
        camera: the camera with its distortion ``(k1, k2, p1, p2, k3)``.
        new_camera: the distortion-free target camera (size and ``K``); default
            :func:`undistorted_camera` with the same ``K``.
        interpolation: ``nearest``, ``linear``, ``cubic`` or ``lanczos``.

    Returns:
        (h', w'[, 3]) uint8 image of ``new_camera``; pixels that map outside the source are 0.

    Raises:
        ValidationError: the image is not ``camera``'s size (naming both), not uint8, or the
            new camera has distortion.
    """
    cam = _check_camera(camera)
    img = check_image(image, "image")
    size = image_size_of(img)
    if size != (cam.width, cam.height):
        raise ValidationError(
            f"the image is {size[0]}x{size[1]} px but the camera was calibrated for "
            f"{cam.width}x{cam.height} px images"
        )
    target = (
        undistorted_camera(cam) if new_camera is None else _check_camera(new_camera, "new_camera")
    )
    if np.any(target.dist):
        raise ValidationError("`new_camera` must have no distortion (`dist` = 0)")
    if interpolation not in INTERPOLATIONS:
        raise ValidationError(
            f"`interpolation` must be one of {', '.join(INTERPOLATIONS)}, got {interpolation!r}"
        )
    maps, _ = cv2.initUndistortRectifyMap(
        np.array(cam.K),
        np.array(cam.dist),
        np.eye(3),
        np.array(target.K),
        (target.width, target.height),
        cv2.CV_32FC2,
    )
    return np.asarray(
        cv2.remap(img, maps, None, INTERPOLATIONS[interpolation], borderMode=cv2.BORDER_CONSTANT)
    )


def undistort_pixels(
    pixels: Any, camera: Camera, *, new_camera: Camera | None = None
) -> np.ndarray:
    """Map (n, 2) float64 observed (distorted) pixels to the undistorted image's pixels.

    Args:
        pixels: (n, 2) float64 pixel coordinates (x = column, y = row) in ``camera``'s image.
        camera: the camera with distortion.
        new_camera: the distortion-free target camera; default: same ``K``.

    Returns:
        (n, 2) float64 pixels of ``new_camera``; NaN rows where the distortion has no valid
        inverse (beyond its fold-over).
    """
    cam = _check_camera(camera)
    target = (
        undistorted_camera(cam) if new_camera is None else _check_camera(new_camera, "new_camera")
    )
    uv = check_array(pixels, "pixels", shape=(None, 2), dtype=np.float64)
    xy = cam.pixels_to_normalized(uv, undistort=True)
    return target.normalized_to_pixels(xy)


def distort_pixels(pixels: Any, camera: Camera, *, new_camera: Camera | None = None) -> np.ndarray:
    """Inverse of :func:`undistort_pixels`: (n, 2) undistorted pixels to observed ones.

    Args:
        pixels: (n, 2) float64 pixels of the distortion-free ``new_camera`` image.
        camera: the camera with distortion.
        new_camera: the distortion-free camera; default: same ``K``.

    Returns:
        (n, 2) float64 pixels in ``camera``'s (distorted) image (eq. 2-3 applied).
    """
    cam = _check_camera(camera)
    target = (
        undistorted_camera(cam) if new_camera is None else _check_camera(new_camera, "new_camera")
    )
    uv = check_array(pixels, "pixels", shape=(None, 2), dtype=np.float64)
    xy = target.pixels_to_normalized(uv, undistort=False)
    return cam.normalized_to_pixels(distort_normalized(xy, cam.dist))
