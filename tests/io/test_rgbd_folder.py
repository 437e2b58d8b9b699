"""RGB-D folders: the three layouts on real frames (7-Scenes, Redwood, TUM built from real
frames), time association, poses, intrinsics, and every bad input with its message."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from meshwright.core import Camera, FormatError, ValidationError
from meshwright.io.cameras import write_cameras
from meshwright.io.depth import read_depth_image, read_rgbd_sequence
from meshwright.io.rgbd_folder import (
    associate,
    check_depth_scale,
    open_rgbd_folder,
    parse_intrinsics,
)
from meshwright.io.trajectory import read_redwood_log

KITCHEN = "rgbd/7scenes_redkitchen_400_599"
REDWOOD = "rgbd/redwood_livingroom1_5frames"


@pytest.fixture(scope="module")
def kitchen(data_dir: Path) -> Path:
    path = data_dir / KITCHEN
    assert path.is_dir(), f"{KITCHEN} not in the data folder"  # part of ../shared/data
    return path


@pytest.fixture(scope="module")
def redwood(data_dir: Path) -> Path:
    path = data_dir / REDWOOD
    assert path.is_dir(), f"{REDWOOD} not in the data folder"  # part of ../shared/data
    return path


def _raw(path: Path) -> np.ndarray:
    return np.asarray(cv2.imread(str(path), cv2.IMREAD_UNCHANGED))


def _write16(path: Path, image: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(path), image.astype(np.uint16))


def _seven_scenes_copy(kitchen: Path, dest: Path, frames: range, *, poses: bool = True) -> Path:
    dest.mkdir(parents=True, exist_ok=True)
    for k in frames:
        stem = f"frame-{k:06d}"
        for suffix in (".color.jpg", ".depth.png") + ((".pose.txt",) if poses else ()):
            shutil.copy(kitchen / (stem + suffix), dest / (stem + suffix))
    shutil.copy(kitchen / "camera-intrinsics.txt", dest / "camera-intrinsics.txt")
    return dest


def _redwood_copy(kitchen: Path, dest: Path, frames: range) -> Path:
    for n, k in enumerate(frames):
        stem = f"frame-{k:06d}"
        (dest / "depth").mkdir(parents=True, exist_ok=True)
        (dest / "color").mkdir(parents=True, exist_ok=True)
        shutil.copy(kitchen / f"{stem}.depth.png", dest / "depth" / f"{n:05d}.png")
        shutil.copy(kitchen / f"{stem}.color.jpg", dest / "color" / f"{n:05d}.jpg")
    (dest / "camera_kinect.json").write_text(
        json.dumps(
            {"width": 640, "height": 480, "intrinsic_matrix": [585, 0, 0, 0, 585, 0, 320, 240, 1]}
        )
    )
    return dest


# ----------------------------------------------------------------------------- 7-Scenes


@pytest.mark.slow
def test_seven_scenes_real_frames(kitchen: Path) -> None:
    src = open_rgbd_folder(kitchen)
    assert src.layout == "7scenes" and len(src) == 200
    assert src.names[0] == "frame-000400" and src.names[-1] == "frame-000599"
    assert (src.camera.fx, src.camera.fy, src.camera.cx, src.camera.cy) == (585, 585, 320, 240)
    assert src.depth_scale == 1000 and src.timestamps is None and src.color_camera is None
    depth, color = src.read(3)
    raw = _raw(kitchen / "frame-000403.depth.png")
    assert depth.dtype == np.float32 and depth.shape == (480, 640)
    assert color is not None and color.shape == (480, 640, 3) and color.dtype == np.uint8
    expected = np.where(raw == 65535, 0, raw) / 1000.0
    np.testing.assert_allclose(depth, expected, atol=1e-6)
    median = check_depth_scale(src)
    assert 1.0 < median < 3.0  # a kitchen seen from ~2 m
    # poses equal the files (the rotation re-orthonormalised by < 5e-4)
    assert src.poses is not None and len(src.poses) == 200
    for i in (0, 57, 199):
        M = np.loadtxt(kitchen / f"{src.names[i]}.pose.txt")
        P = src.pose(i)
        assert P is not None
        np.testing.assert_allclose(P, M, atol=5e-4)
        np.testing.assert_allclose(P[:3, :3] @ P[:3, :3].T, np.eye(3), atol=1e-12)


def test_seven_scenes_selection(kitchen: Path) -> None:
    src = open_rgbd_folder(kitchen, first=10, count=5)
    assert len(src) == 5 and src.names == tuple(f"frame-{k:06d}" for k in range(410, 415))
    assert src.poses is not None and src.poses.frame_ids.tolist() == [0, 1, 2, 3, 4]
    P = src.pose(0)
    assert P is not None
    np.testing.assert_allclose(P, np.loadtxt(kitchen / "frame-000410.pose.txt"), atol=5e-4)
    assert not src.is_empty(0)
    frame = src.frame(1)
    np.testing.assert_allclose(frame.pose.as_matrix(), src.pose(1), atol=1e-12)


def test_seven_scenes_without_poses_and_intrinsics(kitchen: Path, tmp_path: Path) -> None:
    folder = _seven_scenes_copy(kitchen, tmp_path / "seq", range(400, 403), poses=False)
    src = open_rgbd_folder(folder)
    assert len(src) == 3 and src.poses is None
    (folder / "camera-intrinsics.txt").unlink()
    with pytest.raises(ValidationError, match=r"--intrinsics fx,fy,cx,cy.*585,585,320,240"):
        open_rgbd_folder(folder)
    src = open_rgbd_folder(folder, intrinsics="585,585,320,240")
    assert src.camera.fx == 585 and src.camera.cy == 240


def test_seven_scenes_some_poses_missing(kitchen: Path, tmp_path: Path) -> None:
    folder = _seven_scenes_copy(kitchen, tmp_path / "seq", range(400, 404))
    (folder / "frame-000402.pose.txt").unlink()
    with pytest.raises(FormatError, match=r"3 of 4 frames have a \.pose\.txt.*frame-000402"):
        open_rgbd_folder(folder)


# ----------------------------------------------------------------------------- Redwood


def test_redwood_real_frames(redwood: Path) -> None:
    src = open_rgbd_folder(redwood)
    assert src.layout == "redwood" and len(src) == 5
    assert (src.camera.fx, src.camera.cx, src.camera.cy) == (525, 319.5, 239.5)
    frames = read_rgbd_sequence(redwood)
    truth = read_redwood_log(redwood / "trajectory.log").as_matrices()
    assert src.poses is not None
    np.testing.assert_array_equal(src.poses.as_matrices(), truth)
    for i in range(5):
        depth, color = src.read(i)
        np.testing.assert_allclose(depth, frames[i].depth, atol=1e-6)
        assert color is not None
        np.testing.assert_array_equal(color, frames[i].color)
    assert 0.5 < check_depth_scale(src) < 5.0


def test_redwood_paired_by_stem(kitchen: Path, tmp_path: Path) -> None:
    folder = _redwood_copy(kitchen, tmp_path / "rw", range(400, 404))
    src = open_rgbd_folder(folder)
    assert src.layout == "redwood" and len(src) == 4 and src.camera.fx == 585
    depth, _ = src.read(2)
    np.testing.assert_allclose(depth, read_depth_image(kitchen / "frame-000402.depth.png"))


# ----------------------------------------------------------------------------- TUM


def _tum_folder(kitchen: Path, dest: Path) -> tuple[Path, list[float], dict[str, np.ndarray]]:
    """A TUM layout from 4 real frames: depth x5 (scale 5000), colour stamps 10 ms after the
    depth stamps listed out of order, an unpaired colour image, a decoy 15 ms away, and a
    ground truth that brackets frame 0, holds frame 1, is 10 ms off frame 2 and misses 3."""
    depth_stamps = [100.0, 100.1, 100.2, 100.3]
    (dest / "rgb").mkdir(parents=True)
    rgb_lines, depth_lines = ["# color images"], ["# depth maps"]
    for k, t in enumerate(depth_stamps):
        raw = _raw(kitchen / f"frame-{400 + k:06d}.depth.png").astype(np.int64)
        raw[raw == 65535] = 0
        _write16(dest / "depth" / f"{t:.6f}.png", np.minimum(raw * 5, 65534))
        shutil.copy(
            kitchen / f"frame-{400 + k:06d}.color.jpg", dest / "rgb" / f"{t + 0.01:.6f}.jpg"
        )
        rgb_lines.append(f"{t + 0.01:.6f} rgb/{t + 0.01:.6f}.jpg")
        depth_lines.append(f"{t:.6f} depth/{t:.6f}.png")
    shutil.copy(kitchen / "frame-000404.color.jpg", dest / "rgb" / "100.115000.jpg")  # decoy
    shutil.copy(kitchen / "frame-000405.color.jpg", dest / "rgb" / "100.350000.jpg")  # unpaired
    rgb_lines += ["100.115000 rgb/100.115000.jpg", "100.350000 rgb/100.350000.jpg"]
    (dest / "rgb.txt").write_text("\n".join(rgb_lines[:1] + rgb_lines[1:][::-1]) + "\n")
    (dest / "depth.txt").write_text("\n".join(depth_lines) + "\n")
    rots = Rotation.from_euler("xyz", [[0, 0, 0], [0, 0, 20], [0, 10, 0], [5, 0, 0], [0, 0, 1]],
                               degrees=True)  # fmt: skip
    gt_t = [99.95, 100.05, 100.1, 100.21, 100.5]
    gt_p = np.array([[0, 0, 0], [0.2, 0, 0], [1, 2, 3], [-1, 0.5, 2], [9, 9, 9]], float)
    lines = ["# timestamp tx ty tz qx qy qz qw"]
    for t, p, q in zip(gt_t, gt_p, rots.as_quat(), strict=True):
        lines.append(" ".join(f"{v:.9f}" for v in [t, *p, *q]))
    (dest / "groundtruth.txt").write_text("\n".join(lines) + "\n")
    expected = {
        "0": np.r_[0.1, 0, 0, Rotation.from_euler("z", 10, degrees=True).as_quat()],
        "1": np.r_[gt_p[2], rots[2].as_quat()],
        "2": np.r_[gt_p[3], rots[3].as_quat()],
    }
    return dest, depth_stamps, expected


def test_tum_layout_time_association(kitchen: Path, tmp_path: Path) -> None:
    folder, stamps, expected = _tum_folder(kitchen, tmp_path / "rgbd_dataset_freiburg1_xyz")
    src = open_rgbd_folder(folder)
    assert src.layout == "tum" and len(src) == 4 and src.depth_scale == 5000
    assert src.timestamps is not None
    np.testing.assert_allclose(src.timestamps, stamps)
    # colour of each depth frame: the one 10 ms later, not the decoy 15 ms from frame 1
    assert [p.name for p in src.color_paths if p] == [f"{t + 0.01:.6f}.jpg" for t in stamps]
    assert any("2 colour images without a depth image; using the 4 pairs" in n for n in src.notes)
    # TUM's default intrinsics with a warning naming the calibrated fr1 values
    assert (src.camera.fx, src.camera.cx, src.camera.cy) == (525, 319.5, 239.5)
    assert any("--intrinsics 517.3,516.5,318.6,255.3" in n for n in src.notes)
    depth, color = src.read(1)
    np.testing.assert_allclose(
        depth, read_depth_image(kitchen / "frame-000401.depth.png"), atol=1e-6
    )
    assert color is not None
    assert 1.0 < check_depth_scale(src) < 3.0
    # ground truth: interpolated for 0, exact for 1, nearest for 2, none for 3
    assert src.poses is not None and src.poses.frame_ids.tolist() == [0, 1, 2]
    assert src.pose(3) is None
    for i in range(3):
        P = src.pose(i)
        assert P is not None
        want = expected[str(i)]
        np.testing.assert_allclose(P[:3, 3], want[:3], atol=1e-9)
        np.testing.assert_allclose(P[:3, :3], Rotation.from_quat(want[3:]).as_matrix(), atol=1e-9)
    assert any("1 of 4 frames have no pose" in n for n in src.notes)
    src = open_rgbd_folder(folder, intrinsics="517.3,516.5,318.6,255.3")
    assert src.camera.fx == 517.3 and not any("default" in n for n in src.notes)
    # the ground truth given as --poses is associated by time too, also for a selection
    moved = tmp_path / "gt.txt"
    shutil.move(folder / "groundtruth.txt", moved)
    assert open_rgbd_folder(folder).poses is None
    src = open_rgbd_folder(folder, poses=moved, first=1, count=2)
    assert src.poses is not None and src.poses.frame_ids.tolist() == [0, 1]
    P = src.pose(0)
    assert P is not None
    np.testing.assert_allclose(P[:3, 3], expected["1"][:3], atol=1e-9)


def test_associate_is_greedy_by_time_difference() -> None:
    first = np.array([1.0, 2.0, 3.0])
    second = np.array([2.012, 1.005, 2.004, 3.5, 0.0])
    assert associate(first, second) == [(0, 1), (1, 2)]
    assert associate(first, second, max_difference=0.6) == [(0, 1), (1, 2), (2, 3)]


def test_tum_nothing_pairs(kitchen: Path, tmp_path: Path) -> None:
    folder, _, _ = _tum_folder(kitchen, tmp_path / "tum")
    (folder / "rgb.txt").write_text("500.0 rgb/100.350000.jpg\n")
    with pytest.raises(FormatError, match=r"no depth image of depth.txt .* within 0.02 s"):
        open_rgbd_folder(folder)


def test_tum_list_names_missing_file(kitchen: Path, tmp_path: Path) -> None:
    folder, _, _ = _tum_folder(kitchen, tmp_path / "tum")
    (folder / "depth.txt").write_text("100.0 depth/nothing.png\n")
    with pytest.raises(FormatError, match=r"depth.txt: line 1 names depth/nothing.png, which"):
        open_rgbd_folder(folder)


# ----------------------------------------------------------------------------- poses given


def test_given_poses_formats_and_counts(kitchen: Path, tmp_path: Path) -> None:
    folder = _redwood_copy(kitchen, tmp_path / "rw", range(400, 405))
    truth = open_rgbd_folder(kitchen, count=5).poses
    assert truth is not None
    M = truth.as_matrices()
    # meshwright's trajectory.txt: frame index + 16 numbers, lines out of order
    lines = [" ".join([str(i)] + [f"{v:.17g}" for v in M[i].ravel()]) for i in (4, 0, 1, 2, 3)]
    (tmp_path / "trajectory.txt").write_text("\n".join(lines) + "\n")
    src = open_rgbd_folder(folder, poses=tmp_path / "trajectory.txt")
    assert src.poses is not None
    np.testing.assert_allclose(src.poses.as_matrices(), M, atol=1e-12)
    # one pose per selected frame
    src = open_rgbd_folder(folder, poses=M[1:3], first=1, count=2)
    np.testing.assert_allclose(src.pose(1), M[2])
    with pytest.raises(ValidationError, match=r"holds 3 poses but the folder has 5 frames"):
        open_rgbd_folder(folder, poses=M[:3])
    (tmp_path / "short.txt").write_text("\n".join(lines[:4]) + "\n")
    with pytest.raises(FormatError, match=r"short.txt: holds 4 poses but the folder has 5"):
        open_rgbd_folder(folder, poses=tmp_path / "short.txt")


def test_folder_trajectory_log_of_another_length(redwood: Path, tmp_path: Path) -> None:
    folder = tmp_path / "rw"
    shutil.copytree(redwood, folder)
    text = (folder / "trajectory.log").read_text().splitlines()
    (folder / "trajectory.log").write_text("\n".join(text[:20]) + "\n")
    with pytest.raises(FormatError, match=r"trajectory.log: holds 4 poses but the folder has 5"):
        open_rgbd_folder(folder)
    # --poses replaces the folder's file
    good = redwood / "trajectory.log"
    assert open_rgbd_folder(folder, poses=good).poses is not None


# ----------------------------------------------------------------------------- intrinsics


def test_parse_intrinsics_forms(tmp_path: Path) -> None:
    cam = parse_intrinsics("585, 586,320,240", width=640, height=480)
    assert (cam.fx, cam.fy, cam.cx, cam.cy, cam.width) == (585, 586, 320, 240, 640)
    o3d = tmp_path / "o3d.json"
    k = [525, 0, 0, 0, 525, 0, 319.5, 239.5, 1]
    o3d.write_text(json.dumps({"width": 640, "height": 480, "intrinsic_matrix": k}))
    assert parse_intrinsics(o3d, width=640, height=480).cx == 319.5
    mw = tmp_path / "cams.json"
    write_cameras([Camera(640, 480, [[500, 0, 300], [0, 501, 200], [0, 0, 1]])], mw)
    assert parse_intrinsics(mw, width=640, height=480).fy == 501
    txt = tmp_path / "camera-intrinsics.txt"
    np.savetxt(txt, [[585, 0, 320], [0, 585, 240], [0, 0, 1]])
    assert parse_intrinsics(txt, width=640, height=480).fx == 585
    given = Camera(640, 480, [[400, 0, 320], [0, 400, 240], [0, 0, 1]])
    assert parse_intrinsics(given, width=640, height=480).fx == 400


def test_parse_intrinsics_bad(tmp_path: Path) -> None:
    with pytest.raises(ValidationError, match=r"'585,585' is neither 4 numbers fx,fy,cx,cy"):
        parse_intrinsics("585,585", width=640, height=480)
    with pytest.raises(ValidationError, match=r"principal point \(640, 480\) lies outside"):
        parse_intrinsics("1170,1170,640,480", width=640, height=480)
    o3d = tmp_path / "o3d.json"
    k = [1050, 0, 0, 0, 1050, 0, 639.5, 479.5, 1]
    o3d.write_text(json.dumps({"width": 1280, "height": 960, "intrinsic_matrix": k}))
    with pytest.raises(FormatError, match=r"for 1280x960 images but the depth images are 640x480"):
        parse_intrinsics(o3d, width=640, height=480)
    bad = tmp_path / "k.txt"
    bad.write_text("1 2 3\n4 5\n")
    with pytest.raises(FormatError, match=r"k.txt: holds 5 numbers; a text intrinsics file"):
        parse_intrinsics(bad, width=640, height=480)


# ----------------------------------------------------------------------------- bad input


def test_depth_and_colour_of_different_lengths(kitchen: Path, tmp_path: Path) -> None:
    folder = _redwood_copy(kitchen, tmp_path / "rw", range(400, 404))
    (folder / "color" / "00003.jpg").unlink()
    src = open_rgbd_folder(folder)
    assert len(src) == 3
    assert any("1 depth image without a colour image; using the 3 pairs" in n for n in src.notes)


def test_nothing_pairs_is_refused(kitchen: Path, tmp_path: Path) -> None:
    folder = _redwood_copy(kitchen, tmp_path / "rw", range(400, 403))
    for k, p in enumerate(sorted((folder / "color").iterdir())):
        p.rename(p.with_name(f"c{k}.jpg"))
    (folder / "color" / "c2.jpg").unlink()
    with pytest.raises(FormatError, match=r"no depth image has a colour image of the same name"):
        open_rgbd_folder(folder)


def test_same_count_other_names_pairs_in_order(kitchen: Path, tmp_path: Path) -> None:
    folder = _redwood_copy(kitchen, tmp_path / "rw", range(400, 403))
    for k, p in enumerate(sorted((folder / "color").iterdir())):
        p.rename(p.with_name(f"c{k}.jpg"))
    src = open_rgbd_folder(folder)
    assert len(src) == 3 and any("paired the 3 of each in sorted order" in n for n in src.notes)
    assert src.color_paths[2] is not None and src.color_paths[2].name == "c2.jpg"


def test_depth_image_of_another_size(kitchen: Path, tmp_path: Path) -> None:
    folder = _seven_scenes_copy(kitchen, tmp_path / "seq", range(400, 403))
    small = cv2.resize(_raw(folder / "frame-000401.depth.png"), (320, 240), cv2.INTER_NEAREST)
    _write16(folder / "frame-000401.depth.png", small)
    with pytest.raises(
        FormatError, match=r"frame-000401.depth.png: depth image is 320x240 but the others"
    ):
        open_rgbd_folder(folder)


def test_colour_of_another_size_is_refused(kitchen: Path, tmp_path: Path) -> None:
    folder = _seven_scenes_copy(kitchen, tmp_path / "seq", range(400, 402))
    img = cv2.imread(str(folder / "frame-000400.color.jpg"))
    cv2.imwrite(str(folder / "frame-000400.color.jpg"), cv2.resize(img, (1280, 960)))
    with pytest.raises(FormatError, match=r"colour image is 1280x960 but the depth images are"):
        open_rgbd_folder(folder)


def test_wrong_depth_scale(kitchen: Path, tmp_path: Path) -> None:
    folder = _seven_scenes_copy(kitchen, tmp_path / "seq", range(400, 403))
    m = check_depth_scale(open_rgbd_folder(folder))  # ~1.26 m
    src = open_rgbd_folder(folder, depth_scale=1e6)
    with pytest.raises(ValidationError) as info:
        check_depth_scale(src)
    found = re.search(
        r"seq: median depth ([\d.]+) mm \(of 3 frames\) is implausible for a depth camera: is "
        r"the depth scale 1e\+06 right\? with 1000 it would be ([\d.]+) m; pass --depth-scale "
        r"1000$",
        str(info.value),
    )
    assert found is not None, str(info.value)
    assert float(found[1]) == pytest.approx(m, abs=0.01)
    assert float(found[2]) == pytest.approx(m, abs=0.01)
    src = open_rgbd_folder(folder, depth_scale=1)
    with pytest.raises(ValidationError, match=r"median depth [\d.]+ km .* with 1000 it would be"):
        check_depth_scale(src)


def test_all_zero_depth_frames(kitchen: Path, tmp_path: Path) -> None:
    folder = _seven_scenes_copy(kitchen, tmp_path / "seq", range(400, 403))
    _write16(folder / "frame-000401.depth.png", np.zeros((480, 640)))
    src = open_rgbd_folder(folder)
    assert [src.is_empty(i) for i in range(3)] == [False, True, False]
    depth, color = src.read(1)
    assert not depth.any() and color is not None
    assert 1.0 < check_depth_scale(src) < 3.0  # the empty frame is passed over
    for name in ("frame-000400.depth.png", "frame-000402.depth.png"):
        _write16(folder / name, np.zeros((480, 640)))
    with pytest.raises(ValidationError, match=r"the 3 depth frames sampled hold no valid depth"):
        check_depth_scale(open_rgbd_folder(folder))


def test_invalid_65535_reads_as_zero(kitchen: Path, tmp_path: Path) -> None:
    folder = _seven_scenes_copy(kitchen, tmp_path / "seq", range(400, 401))
    raw = _raw(folder / "frame-000400.depth.png").copy()
    raw[:10, :10] = 65535
    _write16(folder / "frame-000400.depth.png", raw)
    depth, _ = open_rgbd_folder(folder).read(0)
    assert not depth[:10, :10].any() and depth[200:210, 300:310].all()


def test_unknown_layout_and_empty_folder(tmp_path: Path) -> None:
    folder = tmp_path / "stuff"
    folder.mkdir()
    (folder / "notes.txt").write_text("hello")
    (folder / "img.png").write_bytes(b"")
    with pytest.raises(FormatError) as info:
        open_rgbd_folder(folder)
    text = str(info.value)
    assert (
        "holds no RGB-D frames in a layout meshwright knows (it holds img.png, notes.txt)" in text
    )
    for words in ("Redwood/Open3D: depth/", "TUM RGB-D: rgb.txt and depth.txt", "7-Scenes: frame-"):
        assert words in text
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(FormatError, match=r"empty: is an empty folder; expected RGB-D frames"):
        open_rgbd_folder(empty)
    with pytest.raises(FormatError, match=r"nowhere: does not exist"):
        open_rgbd_folder(tmp_path / "nowhere")


def test_layout_in_a_subfolder_is_named(kitchen: Path, tmp_path: Path) -> None:
    _seven_scenes_copy(kitchen, tmp_path / "outer" / "seq-01", range(400, 401))
    with pytest.raises(FormatError, match=r"the subfolder seq-01/ is in the 7scenes layout"):
        open_rgbd_folder(tmp_path / "outer")


def test_bad_selection(kitchen: Path, tmp_path: Path) -> None:
    folder = _seven_scenes_copy(kitchen, tmp_path / "seq", range(400, 402))
    with pytest.raises(ValidationError, match=r"`first` is 5 but the folder has 2 frames"):
        open_rgbd_folder(folder, first=5)
    with pytest.raises(ValidationError, match=r"`count` must be an integer >= 1"):
        open_rgbd_folder(folder, count=0)


def test_colour_camera_from_a_two_camera_file(kitchen: Path, tmp_path: Path) -> None:
    """A colour camera 4 cm to the right of the depth camera: frames read through it."""
    folder = _seven_scenes_copy(kitchen, tmp_path / "seq", range(400, 401))
    K = [[585.0, 0, 320], [0, 585.0, 240], [0, 0, 1]]
    depth_cam = Camera(640, 480, K, name="depth")
    color_cam = Camera(640, 480, K, t=[-0.04, 0, 0], name="color")
    write_cameras([depth_cam, color_cam], tmp_path / "rig.json")
    src = open_rgbd_folder(folder, intrinsics=tmp_path / "rig.json")
    assert src.color_camera is not None
    np.testing.assert_allclose(src.color_camera.t, [-0.04, 0, 0])
    depth, color = src.read(0)
    stored = src.read_color(0)
    assert color is not None and stored is not None
    v, u = 240, 300
    z = float(depth[v, u])
    uc = u - 585.0 * 0.04 / z  # x_colour = x_depth - 0.04
    lo = int(np.floor(uc))
    w = uc - lo
    want = (1 - w) * stored[v, lo].astype(float) + w * stored[v, lo + 1].astype(float)
    np.testing.assert_allclose(color[v, u].astype(float), want, atol=1.0)


def test_eight_bit_depth_frame(kitchen: Path, tmp_path: Path) -> None:
    folder = _seven_scenes_copy(kitchen, tmp_path / "seq", range(400, 402))
    src = open_rgbd_folder(folder)
    cv2.imwrite(str(folder / "frame-000401.depth.png"), np.full((480, 640), 9, np.uint8))
    with pytest.raises(FormatError, match=r"frame-000401.depth.png: is an 8-bit image"):
        src.read(1)
    np.testing.assert_array_equal(
        src.read_depth(0) > 0, _raw(folder / "frame-000400.depth.png") > 0
    )
