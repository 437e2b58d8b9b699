"""Camera files of OpenCV (YAML/XML), Open3D (JSON) and meshwright: exact round trips, the
real files in shared/data, what OpenCV and Open3D themselves read from our files, errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import open3d as o3d
import pytest
from scipy.spatial.transform import Rotation

from meshwright.core.camera import Camera
from meshwright.core.errors import FormatError
from meshwright.io import load, save
from meshwright.io.camera_files import (
    read_camera_json,
    read_open3d_cameras,
    read_opencv_cameras,
    write_open3d_cameras,
    write_opencv_cameras,
)
from meshwright.io.cameras import CameraList
from meshwright.io.opencv_storage import parse_storage


def _camera(
    seed: int, *, at_origin: bool = False, distorted: bool = True, name: str = ""
) -> Camera:
    rng = np.random.default_rng(seed)
    fx, s, cx, fy, cy = rng.uniform([400, -1, 300, 400, 220], [900, 1, 340, 900, 260])
    K = np.array([[fx, s, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    dist = rng.normal(scale=0.05, size=5) if distorted else np.zeros(5)
    R = np.eye(3) if at_origin else Rotation.random(random_state=seed).as_matrix()
    t = np.zeros(3) if at_origin else rng.normal(size=3)
    return Camera(640, 480, K, dist, R, t, name)


def _assert_same(a: Camera, b: Camera, *, dist: bool = True) -> None:
    assert (a.width, a.height) == (b.width, b.height)
    np.testing.assert_array_equal(a.K, b.K)
    np.testing.assert_array_equal(a.R, b.R)
    np.testing.assert_array_equal(a.t, b.t)
    if dist:
        np.testing.assert_array_equal(a.dist, b.dist)


SETS = {
    "one at the origin": [_camera(1, at_origin=True)],
    "one posed": [_camera(2, name="left cam")],
    "stereo pair": [_camera(3, at_origin=True, name="L"), _camera(4, name="R")],
    "posed pair": [_camera(5), _camera(6)],
    "three": [_camera(7, name="a"), _camera(8, name="b"), _camera(9, name="c")],
}


@pytest.mark.parametrize("suffix", [".yml", ".yaml", ".xml", ".json"])
@pytest.mark.parametrize("which", list(SETS))
def test_round_trip_is_exact(tmp_path: Path, suffix: str, which: str) -> None:
    cameras = SETS[which]
    path = tmp_path / f"cams{suffix}"
    save(cameras, path)
    back = load(path)
    assert isinstance(back, CameraList) and len(back) == len(cameras)
    for a, b in zip(cameras, back, strict=True):
        _assert_same(a, b)
        assert a.name == b.name
    assert "warnings" not in back.meta


@pytest.mark.parametrize("which", list(SETS))
def test_open3d_round_trip_is_exact_without_distortion(tmp_path: Path, which: str) -> None:
    cameras = [c.replace(dist=np.zeros(5)) for c in SETS[which]]
    path = tmp_path / "cams.open3d.json"
    save(cameras, path)
    back = load(path)
    for a, b in zip(cameras, back, strict=True):
        _assert_same(a, b)
    # and Open3D itself reads the same numbers
    if len(cameras) == 1 and which == "one at the origin":
        intr = o3d.io.read_pinhole_camera_intrinsic(str(path))
        np.testing.assert_array_equal(np.asarray(intr.intrinsic_matrix), cameras[0].K)
        assert (intr.width, intr.height) == (640, 480)
    elif len(cameras) == 1:
        params = o3d.io.read_pinhole_camera_parameters(str(path))
        pose = np.asarray(params.extrinsic)
        np.testing.assert_array_equal(pose[:3, :3], cameras[0].R)
        np.testing.assert_array_equal(pose[:3, 3], cameras[0].t)
    else:
        trajectory = o3d.io.read_pinhole_camera_trajectory(str(path))
        assert len(trajectory.parameters) == len(cameras)
        for p, cam in zip(trajectory.parameters, cameras, strict=True):
            np.testing.assert_array_equal(np.asarray(p.intrinsic.intrinsic_matrix)[:2, 2],
                                          cam.K[:2, 2])  # fmt: skip
            np.testing.assert_array_equal(np.asarray(p.extrinsic)[:3, :3], cam.R)


def test_open3d_drops_distortion_with_a_note(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    write_open3d_cameras([_camera(11)], tmp_path / "c.open3d.json")
    err = capsys.readouterr().err
    assert "note: c.open3d.json: Open3D cameras have no lens distortion" in err
    assert not np.any(read_open3d_cameras(tmp_path / "c.open3d.json")[0].dist)


def test_files_written_by_open3d_are_read(tmp_path: Path) -> None:
    intr = o3d.camera.PinholeCameraIntrinsic(640, 480, 525.5, 524.25, 319.5, 239.75)
    o3d.io.write_pinhole_camera_intrinsic(str(tmp_path / "i.json"), intr)
    (cam,) = load(tmp_path / "i.json")
    np.testing.assert_array_equal(cam.K, np.asarray(intr.intrinsic_matrix))
    params = o3d.camera.PinholeCameraParameters()
    params.intrinsic = intr
    pose = np.eye(4)
    pose[:3, :3] = Rotation.from_rotvec([0.1, -0.2, 0.3]).as_matrix()
    pose[:3, 3] = [0.5, -1.0, 2.0]
    params.extrinsic = pose
    o3d.io.write_pinhole_camera_parameters(str(tmp_path / "p.json"), params)
    (cam,) = load(tmp_path / "p.json")
    np.testing.assert_allclose(cam.R, pose[:3, :3], atol=1e-15)
    np.testing.assert_array_equal(cam.t, pose[:3, 3])


def test_files_we_write_are_read_by_opencv(tmp_path: Path) -> None:
    cam = _camera(12)
    for suffix in (".yml", ".xml"):
        path = tmp_path / f"c{suffix}"
        write_opencv_cameras([cam], path, unit="mm")
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
        np.testing.assert_array_equal(fs.getNode("camera_matrix").mat(), cam.K)
        np.testing.assert_array_equal(fs.getNode("distortion_coefficients").mat().ravel(), cam.dist)
        np.testing.assert_array_equal(fs.getNode("R").mat(), cam.R)
        np.testing.assert_array_equal(fs.getNode("T").mat().ravel(), cam.t)
        assert int(fs.getNode("image_width").real()) == 640
        assert fs.getNode("unit").string() == "mm"
        fs.release()
        assert load(path).unit == "mm"


# -- real files -------------------------------------------------------------------------------
def test_opencv_sample_intrinsics(data_dir: Path) -> None:
    path = data_dir / "calibration" / "opencv_stereo_chessboard_9x6" / "left_intrinsics.yml"
    (cam,) = load(path)
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)  # the reference reader (valid file)
    np.testing.assert_array_equal(cam.K, fs.getNode("camera_matrix").mat())
    np.testing.assert_array_equal(cam.dist, fs.getNode("distortion_coefficients").mat().ravel())
    fs.release()
    assert (cam.width, cam.height) == (640, 480)
    assert cam.fx == pytest.approx(535.91573, abs=1e-5) and cam.dist[0] == pytest.approx(
        -0.266373, abs=1e-6
    )
    assert np.array_equal(cam.R, np.eye(3)) and not np.any(cam.t)


def test_laser_calibration_xml_guesses_its_size_with_a_note(data_dir: Path) -> None:
    path = data_dir / "laser" / "line_laser_plane_calib" / "Parameters.xml"
    (cam,) = load(path)
    assert cam.fx == pytest.approx(1144.4393, abs=1e-4) and cam.fy == pytest.approx(1142.4883)
    assert (cam.width, cam.height) == (1833, 1045)  # 2 c + 1 from the principal point
    assert "took 1833x1045 from the principal point" in " ".join(load(path).meta["warnings"])
    (given,) = read_opencv_cameras(path, image_size=(1920, 1080))
    assert (given.width, given.height) == (1920, 1080)
    # Rw / Tw: the board (world) pose in the camera, as Rodrigues vector and translation
    assert cam.t[2] == pytest.approx(452.66, abs=0.01)
    np.testing.assert_allclose(Rotation.from_matrix(cam.R).as_rotvec(),
                               [0.17756427, -0.28961428, -0.06676571], atol=1e-8)  # fmt: skip


def test_open3d_primesense_intrinsics(data_dir: Path) -> None:
    path = data_dir / "rgbd" / "redwood_livingroom1_5frames" / "camera_primesense.json"
    (cam,) = load(path)
    assert (cam.width, cam.height) == (640, 480)
    assert (cam.fx, cam.fy, cam.cx, cam.cy) == (525.0, 525.0, 319.5, 239.5)
    assert load(path).meta["format"] == "open3d.PinholeCameraIntrinsic"


def test_stereo_sample_files_split_in_intrinsics_and_extrinsics(tmp_path: Path) -> None:
    left, right = _camera(20, at_origin=True), _camera(21)
    fs = cv2.FileStorage(str(tmp_path / "intrinsics.yml"), cv2.FILE_STORAGE_WRITE)
    for key, value in (("M1", left.K), ("D1", left.dist.reshape(1, 5)), ("M2", right.K),
                       ("D2", right.dist.reshape(1, 5))):  # fmt: skip
        fs.write(key, value)
    fs.release()
    fs = cv2.FileStorage(str(tmp_path / "extrinsics.yml"), cv2.FILE_STORAGE_WRITE)
    fs.write("R", right.R)
    fs.write("T", right.t.reshape(3, 1))
    fs.write("Q", np.eye(4))
    fs.release()
    cams = load(tmp_path / "intrinsics.yml")
    assert len(cams) == 2
    _assert_same(cams[0], left.replace(width=cams[0].width, height=cams[0].height))
    _assert_same(cams[1], right.replace(width=cams[1].width, height=cams[1].height))
    notes = " ".join(cams.meta["warnings"])
    assert "R and T read from extrinsics.yml" in notes and "from the principal point" in notes
    with pytest.raises(FormatError, match=r"holds no camera matrix.*keys: R, T, Q.*intrinsics"):
        load(tmp_path / "extrinsics.yml")


def test_ros_camera_info_yaml(tmp_path: Path) -> None:
    (tmp_path / "ost.yaml").write_text(
        "image_width: 752\nimage_height: 480\ncamera_name: narrow_stereo\ncamera_matrix:\n"
        "  rows: 3\n  cols: 3\n  data: [415.5, 0.0, 375.25, 0.0, 416.5, 245.75, 0.0, 0.0, 1.0]\n"
        "distortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n"
        "  data: [-0.3, 0.1, 0.001, -0.002, 0.0]\nrectification_matrix:\n  rows: 3\n  cols: 3\n"
        "  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]\n"
    )
    (cam,) = load(tmp_path / "ost.yaml")
    assert cam.name == "narrow_stereo" and (cam.width, cam.height) == (752, 480)
    assert (cam.fx, cam.cy) == (415.5, 245.75) and cam.dist.tolist() == [
        -0.3,
        0.1,
        0.001,
        -0.002,
        0.0,
    ]


# -- errors -------------------------------------------------------------------------------------
def test_files_that_are_no_camera_files(tmp_path: Path, data_dir: Path) -> None:
    image_list = data_dir / "calibration" / "opencv_stereo_chessboard_9x6" / "stereo_calib.xml"
    with pytest.raises(
        FormatError, match=r"stereo_calib\.xml: holds no camera matrix .*keys: imagelist"
    ):
        load(image_list)
    (tmp_path / "x.json").write_text('{"width": 3, "points": [1, 2]}')
    with pytest.raises(FormatError, match="is JSON but not a camera file meshwright knows"):
        load(tmp_path / "x.json")
    (tmp_path / "a.yml").write_text("just some words\n")
    with pytest.raises(FormatError, match="not an OpenCV calibration file"):
        load(tmp_path / "a.yml")
    (tmp_path / "b.yml").write_text("%YAML:1.0\ncamera_matrix: !!opencv-matrix\n   rows: 3\n"
                                    "   cols: 3\n   dt: d\n   data: [ 1, 2, 3\n")  # fmt: skip
    with pytest.raises(FormatError, match="malformed OpenCV yaml file: a '\\[' or '\\{' is never"):
        load(tmp_path / "b.yml")
    (tmp_path / "c.yml").write_text("%YAML:1.0\ncamera_matrix: !!opencv-matrix\n   rows: 3\n"
                                    "   cols: 3\n   dt: d\n   data: [ 1, 2, 3, 4 ]\n")  # fmt: skip
    with pytest.raises(FormatError, match="a 3x3 matrix holds 4 values"):
        load(tmp_path / "c.yml")
    (tmp_path / "d.yml").write_text(
        "%YAML:1.0\nimage_width: 640\nimage_height: 480\ndistortion_model: equidistant\n"
        "K: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [500, 0, 320, 0, 500, "
        "240, 0, 0, 1]\n"
    )
    with pytest.raises(FormatError, match="equidistant \\(fisheye\\) distortion model is not"):
        load(tmp_path / "d.yml")
    (tmp_path / "e.xml").write_text(
        '<?xml version="1.0"?><opencv_storage><cameraMatrix type_id="opencv-matrix"><rows>3'
        "</rows><cols>3</cols><dt>d</dt><data>500 0 320 0 500 240 0 0 1</data></cameraMatrix>"
        '<distCoeffs type_id="opencv-matrix"><rows>1</rows><cols>8</cols><dt>d</dt><data>'
        "0.1 0.01 0 0 0 0.2 0 0</data></distCoeffs></opencv_storage>"
    )
    with pytest.raises(FormatError, match="8 coefficients with non-zero k4"):
        load(tmp_path / "e.xml")
    (tmp_path / "f.xml").write_text('<?xml version="1.0"?><!DOCTYPE x [<!ENTITY a "b">]><x/>')
    with pytest.raises(FormatError, match="DTD or entities are not read"):
        load(tmp_path / "f.xml")


def test_geometry_and_cameras_do_not_mix_in_convert(tmp_path: Path) -> None:
    from meshwright.io.convert import prepare_conversion

    with pytest.raises(FormatError, match=r"holds 2 cameras; write cameras to \.json"):
        prepare_conversion(SETS["stereo pair"], tmp_path / "c.json", tmp_path / "c.ply")
    from meshwright.core.pointcloud import PointCloud

    with pytest.raises(FormatError, match=r"holds a point cloud, not cameras for \.yml"):
        prepare_conversion(PointCloud(np.zeros((3, 3))), tmp_path / "p.ply", tmp_path / "p.yml")


def test_opencv_json_filestorage_is_recognised(tmp_path: Path) -> None:
    cam = _camera(30, at_origin=True)
    fs = cv2.FileStorage(str(tmp_path / "c.json"), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", 640)
    fs.write("image_height", 480)
    fs.write("camera_matrix", cam.K)
    fs.write("distortion_coefficients", cam.dist.reshape(5, 1))
    fs.release()
    (back,) = read_camera_json(tmp_path / "c.json")
    _assert_same(back, cam)


def test_parse_storage_keeps_nested_values() -> None:
    doc = parse_storage(
        '%YAML:1.0\n---\nname: "a: b"\nsizes: [ 1, 2.5,\n  3 ]\ncams:\n   -\n      k: 1\n'
        "   - { k: 2, v: [ .Nan, -.Inf ] }\n   - k: 3\n     j: 4\n"
    )
    assert doc["name"] == "a: b" and doc["sizes"] == [1, 2.5, 3]
    assert doc["cams"][0] == {"k": 1} and doc["cams"][2] == {"k": 3, "j": 4}
    assert np.isnan(doc["cams"][1]["v"][0]) and doc["cams"][1]["v"][1] == -np.inf


# -- the command line -------------------------------------------------------------------------
def _cli(*args: object) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "meshwright", *map(str, args)],
                          capture_output=True, text=True, timeout=300, check=False)  # fmt: skip


def test_convert_and_info_on_camera_files(tmp_path: Path, data_dir: Path) -> None:
    src = data_dir / "calibration" / "opencv_stereo_chessboard_9x6" / "left_intrinsics.yml"
    res = _cli("convert", src, tmp_path / "cams.json")
    assert res.returncode == 0, res.stderr
    res = _cli("convert", tmp_path / "cams.json", tmp_path / "intrinsics.yml")
    assert res.returncode == 0, res.stderr
    _assert_same(load(tmp_path / "intrinsics.yml")[0], load(src)[0])
    doc = json.loads((tmp_path / "cams.json").read_text())
    assert doc["format"] == "meshwright.cameras" and doc["cameras"][0]["width"] == 640
    res = _cli("info", tmp_path / "intrinsics.yml", "--json")
    assert res.returncode == 0, res.stderr
    summary = json.loads(res.stdout)
    assert summary["type"] == "cameras" and summary["cameras"] == 1
    assert summary["image_sizes"] == ["640x480"] and summary["focal_px"] == [535.916]
    assert summary["distortion"]["k1"] == pytest.approx(-0.2663726)
    res = _cli("convert", tmp_path / "cams.json", tmp_path / "cams.ply")
    assert res.returncode == 2 and "holds 1 camera; write cameras to" in res.stderr
