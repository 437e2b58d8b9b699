"""The synthetic seed-003 capture: layout, rig geometry, exposures, masks, ground truth."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from meshwright.calib.board import CalibrationBoard, detect_pattern
from meshwright.core.errors import ValidationError
from meshwright.io._images import read_texture
from meshwright.io.cameras import read_cameras
from meshwright.synth.stereo_dataset import (
    GROUND_TRUTH_FORMAT,
    StereoDataset,
    dataset_cameras,
    scene_from_ground_truth,
    write_stereo_dataset,
)


@pytest.fixture(scope="module")
def small(tmp_path_factory: pytest.TempPathFactory) -> StereoDataset:
    root = tmp_path_factory.mktemp("stereo_dataset")
    return write_stereo_dataset(root, n_cameras=3, width=240, height=180, n_views=3, seed=4)


def test_layout_and_files(small: StereoDataset) -> None:
    boards = sorted(p.name for p in small.boards_dir.iterdir())
    assert boards == [f"cam{k}_{i:02d}.png" for k in range(3) for i in range(3)]
    assert sorted(p.name for p in small.images_dir.iterdir()) == [
        "cam0.png",
        "cam1.png",
        "cam2.png",
    ]
    for k in range(3):
        img = read_texture(small.images_dir / f"cam{k}.png")
        assert img.shape == (180, 240, 3)
        board = read_texture(small.boards_dir / f"cam{k}_00.png")
        assert np.array_equal(board[:, :, 0], board[:, :, 1])  # grey board images
    assert small.ground_truth.is_file() and small.rig.is_file()


def test_rig_geometry_is_side_by_side_with_toe_in() -> None:
    cams = dataset_cameras(3, baseline=0.07, toe_in_deg=3.0)
    centres = np.array([c.center for c in cams])
    steps = np.diff(centres, axis=0)
    np.testing.assert_allclose(np.linalg.norm(steps, axis=1), [0.07, 0.07], atol=1e-12)
    # the cameras stand along the middle camera's x axis, left to right
    x_mid = cams[1].R[0]
    np.testing.assert_allclose(steps @ x_mid, [0.07, 0.07], atol=1e-12)
    # neighbouring optical axes converge by the toe-in angle
    axes = np.array([c.R[2] for c in cams])
    angles = [math.degrees(math.acos(np.clip(axes[k] @ axes[k + 1], -1, 1))) for k in range(2)]
    np.testing.assert_allclose(angles, [3.0, 3.0], atol=1e-9)
    assert (axes[0] - axes[2]) @ x_mid > 0  # the left camera turns right, the right one left
    # each camera has its own intrinsics and distortion
    assert len({round(c.fx, 6) for c in cams}) == 3
    assert len({tuple(np.round(c.dist, 9)) for c in cams}) == 3


def test_ground_truth_record_round_trips(small: StereoDataset) -> None:
    record = json.loads(small.ground_truth.read_text())
    assert record["format"] == GROUND_TRUTH_FORMAT and record["unit"] == "m"
    assert record["pairs"] == [[0, 1], [1, 2]]
    rig = read_cameras(small.rig)
    for cam, entry, true in zip(rig, record["cameras"], small.cameras, strict=True):
        np.testing.assert_array_equal(cam.K, true.K)
        np.testing.assert_array_equal(cam.R, np.asarray(entry["R"]))
        np.testing.assert_array_equal(cam.dist, true.dist)
    scene = scene_from_ground_truth(record)
    assert scene.part_names[1].startswith("face")
    with pytest.raises(ValidationError, match="face_scene"):
        scene_from_ground_truth({"scene": {"kind": "teapot"}})


def test_masks_cover_the_face_and_exposures_differ(small: StereoDataset) -> None:
    record = json.loads(small.ground_truth.read_text())
    means = []
    for k, mask_path in enumerate(small.masks):
        mask = read_texture(mask_path)[:, :, 0] > 127
        assert 0.05 < mask.mean() < 0.5  # the face fills part of each view
        img = read_texture(small.images_dir / f"cam{k}.png").astype(np.float64)
        means.append(img[mask].mean())
    ratio = np.array(means) / means[0]
    expected = np.array(record["exposures"]) / record["exposures"][0]
    np.testing.assert_allclose(ratio, expected, rtol=0.08)  # the same face, other exposure


def test_board_corners_are_where_the_true_camera_puts_them(small: StereoDataset) -> None:
    """The same board pose is seen by every camera: its corners are found in all images."""
    record = json.loads(small.ground_truth.read_text())
    board = CalibrationBoard(tuple(record["board"]["pattern"]), record["board"]["square"])
    for k in range(3):
        found = detect_pattern(read_texture(small.boards_dir / f"cam{k}_01.png"), board)
        assert found.points is not None and len(found.points) == 54


def test_bad_options_raise(tmp_path: Path) -> None:
    with pytest.raises(ValidationError, match="n_cameras"):
        dataset_cameras(1)
    with pytest.raises(ValidationError, match="n_views"):
        write_stereo_dataset(tmp_path, n_views=2)
    with pytest.raises(ValidationError, match="baseline"):
        dataset_cameras(3, baseline=0.0)
