"""A synthetic seed-003 capture on disk: a three-camera rig, chessboard images and face images.

Seed 003 used three cameras side by side (left, middle, right), calibrated pairwise from
chessboard images, and reconstructed a face from the left-middle and middle-right pairs.
:func:`write_stereo_dataset` builds the same capture with known ground truth:

- ``n_cameras`` cameras (default 3) on a horizontal line ``baseline`` metres apart, looking
  down at :func:`meshwright.synth.scene.face_scene` (metres, z up) from ``distance`` metres at
  ``elevation_deg``; each camera turns ``toe_in_deg`` towards the middle one per step (a
  converging rig), and has its own intrinsics and Brown distortion;
- ``boards/cam<k>_<nn>.png``: the same ``n_views`` chessboard poses seen by every camera (grey,
  :func:`meshwright.synth.chessboard.render_chessboard`; each pose fits all images);
- ``images/cam<k>.png``: one RGB image of the face per camera, each with its own exposure
  (the global colour differences seed 003 normalises, eq. 4-6);
- ``ground_truth/cam<k>_mask.png``: the true face mask of each image (255 = face);
- ``ground_truth/rig.json``: the true cameras (meshwright cameras file, world frame, metres);
- ``ground_truth.json``: camera poses, intrinsics, exposures, board and scene parameters.

Folder layout (what ``meshwright stereo run --boards DIR --images DIR`` reads)::

    <out_dir>/boards/cam0_00.png ... cam2_07.png
    <out_dir>/images/cam0.png cam1.png cam2.png
    <out_dir>/ground_truth/cam0_mask.png ... rig.json
    <out_dir>/ground_truth.json

Hand-written: only the rig layout and the file writing; rendering is :mod:`meshwright.synth`'s
(the board poses that fit every camera: :func:`meshwright.synth.chessboard.chessboard_poses`).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from meshwright.core.atomic import atomic_path, write_text_atomic
from meshwright.core.camera import Camera
from meshwright.core.checks import check_positive
from meshwright.core.errors import ValidationError
from meshwright.core.transform import RigidTransform
from meshwright.io.cameras import write_cameras
from meshwright.synth.chessboard import Chessboard, chessboard_poses, render_chessboard
from meshwright.synth.render import render
from meshwright.synth.scene import Scene, face_scene
from meshwright.synth.viewpoints import intrinsics, view_from

GROUND_TRUTH_FILE = "ground_truth.json"
GROUND_TRUTH_FORMAT = "meshwright.stereo_dataset"
#: part label of the face relief in :func:`face_scene` (0 is the ground)
FACE_LABEL = 1


@dataclass(frozen=True)
class StereoDataset:
    """Where :func:`write_stereo_dataset` wrote the capture (see the module docstring).

    Attributes:
        root: the data set folder.
        boards_dir: chessboard images ``cam<k>_<nn>.png``.
        images_dir: face images ``cam<k>.png``.
        ground_truth: the ``ground_truth.json`` file.
        rig: the true cameras (meshwright cameras file).
        masks: true face mask per camera (PNG, 255 = face).
        cameras: the true cameras (world frame, metres), in camera order.
    """

    root: Path
    boards_dir: Path
    images_dir: Path
    ground_truth: Path
    rig: Path
    masks: tuple[Path, ...]
    cameras: tuple[Camera, ...]


def _save_png(image: np.ndarray, path: Path) -> None:
    """Write an (h, w) grey or (h, w, 3) RGB uint8 image as a fast-compressed PNG, atomically.

    OpenCV's PNG encoder at compression 1 (Pillow's default level is ~30x slower on noisy
    images; the data set is written in every end-to-end test).
    """
    bgr = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
    with atomic_path(path) as tmp:
        if not cv2.imwrite(str(tmp), bgr, [cv2.IMWRITE_PNG_COMPRESSION, 1]):
            raise ValidationError(f"could not write the image {path}")


def _ry(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def dataset_cameras(
    n_cameras: int = 3,
    *,
    width: int = 480,
    height: int = 360,
    baseline: float = 0.07,
    toe_in_deg: float = 3.0,
    distance: float = 0.55,
    elevation_deg: float = 70.0,
    target: tuple[float, float, float] = (0.0, 0.0, 0.02),
) -> tuple[Camera, ...]:
    """The rig of :func:`write_stereo_dataset`: cameras left to right, world poses, metres.

    Args:
        n_cameras: cameras on the line (>= 2); pairs are consecutive cameras.
        width, height: image size, px.
        baseline: distance between neighbouring cameras, metres.
        toe_in_deg: rotation of each camera about its y axis towards the middle camera, per
            step along the line, degrees.
        distance: middle of the rig to ``target``, metres.
        elevation_deg: view elevation above the ground plane, degrees.
        target: (3,) point the middle of the rig looks at, metres.

    Returns:
        ``n_cameras`` cameras named ``cam0`` .. ``cam<n-1>`` with focal lengths near the image
        width, principal points off-centre and small distortions, different per camera.
    """
    if isinstance(n_cameras, bool) or not isinstance(n_cameras, int) or n_cameras < 2:
        raise ValidationError(f"`n_cameras` must be an integer >= 2, got {n_cameras!r}")
    b = check_positive(baseline, "baseline")
    mid = intrinsics(width, height, fx=float(width))
    mid = view_from(mid, target, distance=distance, elevation_deg=elevation_deg)
    cams = []
    for k in range(n_cameras):
        offset = k - (n_cameras - 1) / 2.0
        centre = mid.center + offset * b * mid.R[0]
        R = _ry(math.radians(toe_in_deg) * offset) @ mid.R
        j = (k % 3) - 1  # -1, 0, 1: per-camera variations
        fx = width * (1.0 + 0.01 * j)
        intr = intrinsics(
            width,
            height,
            fx=fx,
            fy=fx * (1.0 + 0.002 * j),
            cx=(width - 1) / 2.0 + 0.01 * width * j,
            cy=(height - 1) / 2.0 - 0.008 * height * j,
            dist=(-0.08 - 0.02 * j, 0.02 + 0.01 * j, 3e-4 * j, -2e-4 * j, 0.0),
        )
        cams.append(intr.replace(R=R, t=-R @ centre, name=f"cam{k}"))
    return tuple(cams)


def _relative(first: Camera, other: Camera) -> RigidTransform:
    """The transform from ``first``'s camera frame to ``other``'s."""
    R = other.R @ first.R.T
    return RigidTransform(R, other.t - R @ first.t)


def _exposures(n: int) -> list[float]:
    pattern = (1.0, 0.82, 1.12, 0.9)
    return [pattern[k % len(pattern)] for k in range(n)]


def scene_from_ground_truth(record: dict[str, Any]) -> Scene:
    """Rebuild the ground-truth scene of a ``ground_truth.json`` record (metres).

    Raises:
        ValidationError: the record names no known scene.
    """
    spec = record.get("scene")
    if not isinstance(spec, dict) or spec.get("kind") != "face_scene":
        raise ValidationError(f"ground truth `scene` must be a face_scene record, got {spec!r}")
    try:
        return face_scene(height=float(spec["height"]), texture_seed=int(spec["texture_seed"]))
    except (KeyError, TypeError, ValueError) as exc:
        raise ValidationError(f"ground truth `scene` is malformed: {exc}") from None


def write_stereo_dataset(
    out_dir: str | os.PathLike[str],
    *,
    n_cameras: int = 3,
    seed: int = 0,
    width: int = 480,
    height: int = 360,
    n_views: int = 8,
    baseline: float = 0.07,
    toe_in_deg: float = 3.0,
    distance: float = 0.55,
    elevation_deg: float = 70.0,
    face_height: float = 0.05,
    noise: float = 1.0,
    pattern: tuple[int, int] = (9, 6),
    square: float = 0.025,
) -> StereoDataset:
    """Render a seed-003 capture with ground truth into ``out_dir`` (module docstring).

    Args:
        out_dir: target folder (created; existing files of the same names are replaced).
        n_cameras: cameras side by side (>= 2).
        seed: seeds the board poses, the sensor noise and the face texture.
        width, height: image size, px.
        n_views: chessboard poses (each seen by every camera), >= 3.
        baseline, toe_in_deg, distance, elevation_deg: the rig, see :func:`dataset_cameras`
            (metres, degrees).
        face_height: height of the face relief, metres.
        noise: Gaussian sensor noise, digital numbers.
        pattern: chessboard inner corners (cols, rows).
        square: chessboard square side, metres.

    Returns:
        StereoDataset with the paths and the true cameras.

    Raises:
        ValidationError: bad options. DegenerateGeometryError: the board cannot be placed
            inside every camera's image.
    """
    if isinstance(n_views, bool) or not isinstance(n_views, int) or n_views < 3:
        raise ValidationError(f"`n_views` must be an integer >= 3, got {n_views!r}")
    root = Path(out_dir)
    boards_dir, images_dir, gt_dir = root / "boards", root / "images", root / "ground_truth"
    for folder in (boards_dir, images_dir, gt_dir):
        folder.mkdir(parents=True, exist_ok=True)
    cams = dataset_cameras(
        n_cameras,
        width=width,
        height=height,
        baseline=baseline,
        toe_in_deg=toe_in_deg,
        distance=distance,
        elevation_deg=elevation_deg,
    )
    board = Chessboard(pattern=pattern, square=check_positive(square, "square"), border=square)
    local = tuple(c.replace(R=np.eye(3), t=np.zeros(3)) for c in cams)
    relative = tuple(_relative(cams[0], c) for c in cams[1:])
    poses = chessboard_poses(
        board, local, n_views=n_views, max_tilt_deg=35.0, relative=relative, seed=seed
    )
    rng = np.random.default_rng([seed, 3])
    exposures = _exposures(n_cameras)
    for k, cam in enumerate(local):
        rel = RigidTransform.identity() if k == 0 else relative[k - 1]
        for i, pose in enumerate(poses):
            image = render_chessboard(
                board, cam, rel @ pose, exposure=0.85 + 0.15 * exposures[k], noise=noise, rng=rng
            )
            _save_png(image, boards_dir / f"cam{k}_{i:02d}.png")
    scene = face_scene(height=face_height, texture_seed=seed)
    masks = []
    for k, cam in enumerate(cams):
        shot = render(scene, cam, exposure=exposures[k], noise=noise, seed=seed * 101 + k)
        _save_png(np.asarray(shot.image), images_dir / f"cam{k}.png")
        mask_path = gt_dir / f"cam{k}_mask.png"
        _save_png(np.where(shot.labels == FACE_LABEL, 255, 0).astype(np.uint8), mask_path)
        masks.append(mask_path)
    rig_path = gt_dir / "rig.json"
    write_cameras(list(cams), rig_path, unit="m")
    record = {
        "format": GROUND_TRUTH_FORMAT,
        "version": 1,
        "unit": "m",
        "frame": "world: metres, z up, ground plane z = 0",
        "scene": {"kind": "face_scene", "height": face_height, "texture_seed": seed},
        "cameras": [c.to_dict() for c in cams],
        "pairs": [[k, k + 1] for k in range(n_cameras - 1)],
        "exposures": exposures,
        "board": {"pattern": list(pattern), "square": square, "n_views": n_views},
        "rig": {
            "baseline": baseline,
            "toe_in_deg": toe_in_deg,
            "distance": distance,
            "elevation_deg": elevation_deg,
        },
        "images": [f"images/cam{k}.png" for k in range(n_cameras)],
        "masks": [f"ground_truth/cam{k}_mask.png" for k in range(n_cameras)],
        "seed": seed,
        "noise": noise,
    }
    gt_path = root / GROUND_TRUTH_FILE
    write_text_atomic(gt_path, json.dumps(record, indent=1) + "\n")
    return StereoDataset(root, boards_dir, images_dir, gt_path, rig_path, tuple(masks), cams)
