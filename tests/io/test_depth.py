"""Depth images and RGB-D frames: Redwood, TUM, NYU, SUN, round trips, validation."""

from __future__ import annotations

import re
from pathlib import Path

import cv2
import numpy as np
import pytest

from meshwright.core import Camera, FormatError, RigidTransform, ValidationError
from meshwright.core.frames import RGBDFrame, Trajectory
from meshwright.io.depth import (
    read_color_image,
    read_depth_image,
    read_open3d_intrinsic,
    read_rgbd_frame,
    read_rgbd_sequence,
    write_depth_image,
)

K525 = [[525.0, 0.0, 319.5], [0.0, 525.0, 239.5], [0.0, 0.0, 1.0]]


def _camera(w: int = 640, h: int = 480) -> Camera:
    return Camera(w, h, K525)


def _reprojection_error(a: RGBDFrame, b: RGBDFrame, step: int = 4) -> float:
    """Median |depth_b(project(backproject_a)) - z|: how well two posed frames agree (m)."""
    v, u = np.mgrid[0 : a.shape[0] : step, 0 : a.shape[1] : step]
    d = a.depth[v, u]
    m = d > 0
    pts = a.camera.backproject(np.column_stack([u[m], v[m]]).astype(float), d[m])
    uv, z = b.camera.project(pts, return_depth=True)
    ok = b.camera.in_image(uv) & (z > 0)
    px = np.round(uv[ok]).astype(int)
    db = b.depth[px[:, 1], px[:, 0]]
    return float(np.median(np.abs(db[db > 0] - z[ok][db > 0])))


# -- real data --------------------------------------------------------------------------------
def test_redwood_sequence(data_dir: Path) -> None:
    frames = read_rgbd_sequence(data_dir / "rgbd" / "redwood_livingroom1_5frames")
    assert [f.name for f in frames] == ["00000", "00001", "00002", "00003", "00004"]
    for f in frames:
        assert (
            f.depth.shape == (480, 640) and f.color is not None and f.color.shape == (480, 640, 3)
        )
        valid = f.depth[f.depth > 0]
        assert valid.size > 0.85 * f.depth.size
        assert valid.min() > 0.9 and valid.max() < 2.8 and 1.7 < np.median(valid) < 2.0
        np.testing.assert_array_equal(f.camera.K, K525)
    # poses are trajectory.log's camera-to-world matrices
    np.testing.assert_allclose(
        frames[0].pose.t, [-0.31057997014702826, 0.5730122438481298, 2.1264800183565487]
    )
    # the frames agree in 3D: back-projected depth of frame 0 lands on frame 4's depth
    err = _reprojection_error(frames[0], frames[4])
    assert err < 0.015
    inverted = [f.replace(camera=f.camera.replace(R=f.pose.R, t=f.pose.t)) for f in frames]
    assert _reprojection_error(inverted[0], inverted[4]) > 3 * err


def test_redwood_intrinsic_json(data_dir: Path) -> None:
    cam = read_open3d_intrinsic(
        data_dir / "rgbd" / "redwood_livingroom1_5frames" / "camera_primesense.json"
    )
    assert (cam.width, cam.height) == (640, 480)
    np.testing.assert_array_equal(cam.K, K525)


def test_tum_depth_scale_5000(data_dir: Path) -> None:
    d = data_dir / "rgbd" / "single_frames_tum_nyu_sun"
    f = read_rgbd_frame(d / "TUM_color.png", d / "TUM_depth.png", _camera(), depth_scale=5000.0)
    valid = f.depth[f.depth > 0]
    assert 0.75 < valid.size / f.depth.size < 0.85
    assert valid.min() > 1.0 and valid.max() < 10.0 and 2.3 < np.median(valid) < 2.5
    # with the default millimetre scale the same image would claim a 12 m median
    assert np.median(read_depth_image(d / "TUM_depth.png")[f.depth > 0]) > 10


def test_nyu_raw_disparity(data_dir: Path) -> None:
    d = data_dir / "rgbd" / "single_frames_tum_nyu_sun"
    f = read_rgbd_frame(d / "NYU_color.ppm", d / "NYU_depth.pgm", _camera(), encoding="nyu")
    valid = f.depth[f.depth > 0]
    assert 0.9 < valid.size / f.depth.size < 0.95
    assert valid.min() > 1.0 and valid.max() < 7.0 and 3.1 < np.median(valid) < 3.4
    # independent decode: the PGM payload read as little-endian raw disparity
    data = (d / "NYU_depth.pgm").read_bytes()
    header = re.match(rb"P5\s+(\d+)\s+(\d+)\s+(\d+)\s", data)
    assert header is not None
    raw = np.frombuffer(data[header.end() :], dtype="<u2").reshape(480, 640).astype(float)
    expected = np.where(raw < 1092.5, 351.3 / (1092.5 - raw), 0.0)
    expected[raw == 2047] = 0.0
    np.testing.assert_allclose(f.depth, expected, rtol=1e-12)


def test_sun_bit_rotation(data_dir: Path) -> None:
    d = data_dir / "rgbd" / "single_frames_tum_nyu_sun"
    f = read_rgbd_frame(d / "SUN_color.jpg", d / "SUN_depth.png", _camera(), encoding="sun")
    valid = f.depth[f.depth > 0]
    assert valid.min() > 1.0 and valid.max() < 10.0 and 2.5 < np.median(valid) < 2.9
    raw = cv2.imread(str(d / "SUN_depth.png"), cv2.IMREAD_UNCHANGED)
    assert (
        f.depth[100, 100]
        == ((int(raw[100, 100]) >> 3) | (int(raw[100, 100]) << 13) & 0xFFFF) / 1000
    )


# -- round trip and writer --------------------------------------------------------------------
@pytest.mark.parametrize("suffix", [".png", ".pgm", ".tif"])
def test_depth_round_trip(tmp_path: Path, suffix: str) -> None:
    rng = np.random.default_rng(6)
    depth = np.round(rng.uniform(0.3, 8.0, (12, 17)), 3)
    depth[0, :3] = 0.0
    write_depth_image(depth, tmp_path / f"d{suffix}")
    np.testing.assert_allclose(read_depth_image(tmp_path / f"d{suffix}"), depth, atol=1e-12)
    write_depth_image(depth, tmp_path / f"t{suffix}", depth_scale=5000.0)
    back = read_depth_image(tmp_path / f"t{suffix}", depth_scale=5000.0)
    np.testing.assert_allclose(back, depth, atol=1e-12)


def test_depth_writer_validation(tmp_path: Path) -> None:
    nan = np.array([[np.nan, 1.0]])
    write_depth_image(nan, tmp_path / "n.png")
    np.testing.assert_array_equal(read_depth_image(tmp_path / "n.png"), [[0.0, 1.0]])
    with pytest.raises(ValidationError, match=r"exceeds 65535.*depth_scale <= "):
        write_depth_image([[70.0]], tmp_path / "x.png")
    with pytest.raises(ValidationError, match=">= 0 metres"):
        write_depth_image([[-1.0]], tmp_path / "x.png")
    with pytest.raises(ValidationError, match="infinite"):
        write_depth_image([[np.inf]], tmp_path / "x.png")
    with pytest.raises(ValidationError, match="shape"):
        write_depth_image(np.zeros((2, 2, 2)), tmp_path / "x.png")
    with pytest.raises(ValidationError, match=r"not '\.jpg'"):
        write_depth_image([[1.0]], tmp_path / "x.jpg")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["n.png"]


def test_non_depth_images_are_refused(tmp_path: Path) -> None:
    cv2.imwrite(str(tmp_path / "grey8.png"), np.zeros((4, 5), np.uint8))
    with pytest.raises(FormatError, match="8-bit image; a 16-bit depth image is expected"):
        read_depth_image(tmp_path / "grey8.png")
    cv2.imwrite(str(tmp_path / "rgb.png"), np.zeros((4, 5, 3), np.uint8))
    with pytest.raises(FormatError, match=r"3-channel \(colour\) image"):
        read_depth_image(tmp_path / "rgb.png")
    (tmp_path / "junk.png").write_bytes(b"\x89PNG\r\n\x1a\nnot really")
    with pytest.raises(FormatError, match="not a readable image"):
        read_depth_image(tmp_path / "junk.png")
    (tmp_path / "empty.png").write_bytes(b"")
    with pytest.raises(FormatError, match="empty"):
        read_depth_image(tmp_path / "empty.png")
    with pytest.raises(FormatError, match="cannot read"):
        read_depth_image(tmp_path / "missing.png")
    with pytest.raises(ValidationError, match="encoding"):
        read_depth_image(tmp_path / "grey8.png", encoding="kinect")  # type: ignore[arg-type]


def test_colour_image_channels(tmp_path: Path) -> None:
    bgr = np.zeros((2, 3, 3), np.uint8)
    bgr[..., 0] = 255  # blue in OpenCV order
    cv2.imwrite(str(tmp_path / "b.png"), bgr)
    np.testing.assert_array_equal(read_color_image(tmp_path / "b.png")[0, 0], [0, 0, 255])
    cv2.imwrite(str(tmp_path / "g.png"), np.full((2, 3), 7, np.uint8))
    np.testing.assert_array_equal(read_color_image(tmp_path / "g.png")[1, 2], [7, 7, 7])


def test_unregistered_pair_and_camera_size(tmp_path: Path) -> None:
    write_depth_image(np.ones((6, 8)), tmp_path / "d.png")
    cv2.imwrite(str(tmp_path / "c.png"), np.zeros((6, 9, 3), np.uint8))
    with pytest.raises(
        FormatError, match=r"9x6 but the depth image .* is 8x6: the pair is not registered"
    ):
        read_rgbd_frame(tmp_path / "c.png", tmp_path / "d.png", Camera(8, 6, K525))
    with pytest.raises(FormatError, match="depth image is 8x6 but the camera is 640x480"):
        read_rgbd_frame(None, tmp_path / "d.png", _camera())
    f = read_rgbd_frame(None, tmp_path / "d.png", Camera(8, 6, K525), timestamp=1.5)
    assert f.color is None and f.timestamp == 1.5 and f.name == "d"


# -- the data class ---------------------------------------------------------------------------
def test_rgbd_frame_validation() -> None:
    cam = Camera(4, 3, K525)
    f = RGBDFrame(np.array([[np.nan, 1, 2, 3]] * 3), np.zeros((3, 4, 3)), cam, 0.5, "f")
    assert f.depth[0, 0] == 0.0 and f.depth.dtype == np.float64 and f.color.dtype == np.uint8
    with pytest.raises(ValueError, match="read-only"):
        f.depth[0, 0] = 1.0
    with pytest.raises(AttributeError):
        f.name = "g"  # type: ignore[misc]
    assert int(f.valid_mask().sum()) == 9
    for kwargs, match in [
        ({"depth": np.ones((3, 5))}, "5x3 pixels but `camera` is 4x3"),
        ({"depth": -np.ones((3, 4))}, ">= 0 metres"),
        ({"depth": np.full((3, 4), np.inf)}, "infinite"),
        ({"color": np.zeros((3, 4))}, r"`color` must have shape \(3, 4, 3\)"),
        ({"timestamp": float("nan")}, "timestamp"),
        ({"camera": "cam"}, "must be a Camera"),
    ]:
        with pytest.raises(ValidationError, match=match):
            f.replace(**kwargs)
    moved = cam.replace(R=RigidTransform.from_euler("y", [30], degrees=True).R, t=[1.0, 2.0, 3.0])
    g = f.replace(camera=moved)
    np.testing.assert_allclose(g.pose.apply([[0.0, 0.0, 0.0]])[0], moved.center)


def test_sequence_without_pose_for_a_frame(tmp_path: Path) -> None:
    (tmp_path / "depth").mkdir()
    (tmp_path / "color").mkdir()
    for k in range(2):
        write_depth_image(np.ones((3, 4)), tmp_path / "depth" / f"{k:05d}.png")
        cv2.imwrite(str(tmp_path / "color" / f"{k:05d}.jpg"), np.zeros((3, 4, 3), np.uint8))
    cam = Camera(4, 3, K525)
    frames = read_rgbd_sequence(tmp_path, camera=cam)  # no trajectory.log: identity poses
    assert len(frames) == 2 and frames[1].color is not None
    np.testing.assert_array_equal(frames[1].pose.t, [0, 0, 0])
    one = Trajectory([RigidTransform()], frame_ids=[0])
    with pytest.raises(FormatError, match="no pose for frame 1"):
        read_rgbd_sequence(tmp_path, camera=cam, trajectory=one)
    with pytest.raises(FormatError, match="no camera intrinsic JSON"):
        read_rgbd_sequence(tmp_path)
    with pytest.raises(FormatError, match="not a folder"):
        read_rgbd_sequence(tmp_path / "nothing")
