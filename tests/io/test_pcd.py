"""PCD: round trips of every encoding (organised or not), PCL/Open3D files compared with
Open3D's reader, Open3D reading what is written, and errors on damaged headers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import open3d as o3d
import pytest

import meshwright.io
from meshwright.core.errors import FormatError, ValidationError
from meshwright.core.pointcloud import PointCloud
from meshwright.io._images import encode_png
from meshwright.io.pcd import read_pcd, write_pcd

ENCODINGS = ["ascii", "binary", "binary_compressed"]


def _cloud(n: int = 70) -> PointCloud:
    rng = np.random.default_rng(6)
    a = rng.normal(size=(n, 3, 3))
    return PointCloud(
        rng.normal(size=(n, 3)) * 10,
        rng.integers(0, 256, (n, 3)),
        rng.normal(size=(n, 3)),
        {
            "curvature": rng.random(n).astype(np.float32),
            "intensity": rng.integers(0, 4000, n).astype(np.uint16),
            "track_id": rng.integers(-(2**40), 2**40, n),
            "fpfh": rng.random((n, 33)).astype(np.float32),
            "covariance": a @ a.transpose(0, 2, 1),
        },
        unit="m",
        meta={"viewpoint": (1.0, 2.0, 3.0, 1.0, 0.0, 0.0, 0.0)},
    )


def _assert_same(back: PointCloud, cloud: PointCloud, cast: type = np.float64) -> None:
    np.testing.assert_array_equal(back.points, cloud.points.astype(cast))
    np.testing.assert_array_equal(back.normals, cloud.normals.astype(cast))
    np.testing.assert_array_equal(back.colors, cloud.colors)
    assert set(back.attributes) == set(cloud.attributes)
    for name, values in cloud.attributes.items():
        if name != "pixel_index":
            assert back.attributes[name].dtype == values.dtype, name
        np.testing.assert_array_equal(back.attributes[name], values, err_msg=name)


@pytest.mark.parametrize("data", ENCODINGS)
def test_round_trip_is_exact_with_doubles(tmp_path: Path, data: str) -> None:
    cloud = _cloud()
    write_pcd(cloud, tmp_path / "c.pcd", data=data, float_size=8)
    back = read_pcd(tmp_path / "c.pcd")
    _assert_same(back, cloud)
    assert back.unit == "m" and back.meta["viewpoint"] == cloud.meta["viewpoint"]
    assert back.meta["pcd_data"] == data


@pytest.mark.parametrize("data", ENCODINGS)
def test_default_floats_are_exact_float32(tmp_path: Path, data: str) -> None:
    cloud = _cloud()
    write_pcd(cloud, tmp_path / "c.pcd", data=data)
    _assert_same(read_pcd(tmp_path / "c.pcd"), cloud, cast=np.float32)


@pytest.mark.parametrize("data", ENCODINGS)
def test_organised_round_trip_restores_the_grid(tmp_path: Path, data: str) -> None:
    rng = np.random.default_rng(7)
    height, width = 4, 5
    pixel = np.sort(rng.choice(height * width, 13, replace=False))
    cloud = PointCloud(
        rng.normal(size=(13, 3)),
        rng.integers(0, 256, (13, 3)),
        attributes={"pixel_index": pixel, "intensity": rng.random(13).astype(np.float32)},
        meta={"grid_shape": (height, width)},
    )
    path = tmp_path / "o.pcd"
    write_pcd(cloud, path, data=data, float_size=8)
    header = path.read_bytes().split(b"DATA")[0].decode()
    assert "WIDTH 5\nHEIGHT 4\n" in header and "POINTS 20\n" in header
    back = read_pcd(path)
    assert back.meta["grid_shape"] == (4, 5)
    np.testing.assert_array_equal(back.points, cloud.points)
    np.testing.assert_array_equal(back.colors, cloud.colors)
    np.testing.assert_array_equal(back.attributes["pixel_index"], pixel)
    np.testing.assert_array_equal(back.attributes["intensity"], cloud.attributes["intensity"])
    write_pcd(cloud, path, data=data)  # Open3D reads only 4-byte binary coordinates
    o3d_cloud = o3d.io.read_point_cloud(str(path))  # and keeps the NaN grid points
    assert len(o3d_cloud.points) == 20
    assert np.isfinite(np.asarray(o3d_cloud.points)).all(axis=1).sum() == 13


@pytest.mark.parametrize("data", ENCODINGS)
def test_open3d_reads_what_is_written(tmp_path: Path, data: str) -> None:
    cloud = _cloud()
    cloud = PointCloud(cloud.points, cloud.colors, cloud.normals)
    write_pcd(cloud, tmp_path / "c.pcd", data=data)
    o3d_cloud = o3d.io.read_point_cloud(str(tmp_path / "c.pcd"))
    # Open3D parses ascii floats as doubles: the printed float32 to its 9 digits
    np.testing.assert_allclose(np.asarray(o3d_cloud.points), cloud.points, rtol=1e-7)
    np.testing.assert_allclose(np.asarray(o3d_cloud.normals), cloud.normals, atol=1e-6)
    np.testing.assert_array_equal(np.round(np.asarray(o3d_cloud.colors) * 255), cloud.colors)


def test_pcl_ascii_colour_conventions(tmp_path: Path) -> None:
    head = ("VERSION 0.7\nFIELDS x y z rgb\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\n"
            "WIDTH 2\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\nDATA ascii\n")  # fmt: skip
    packed = int(np.array([0xFF102030], dtype=np.uint32)[0])
    as_float = float(np.array([0x00405060], dtype=np.uint32).view(np.float32)[0])
    (tmp_path / "c.pcd").write_text(head + f"0 0 0 {packed}\n1 1 1 {as_float!r}\n")
    cloud = read_pcd(tmp_path / "c.pcd")
    assert cloud.colors.tolist() == [[0x10, 0x20, 0x30], [0x40, 0x50, 0x60]]


def test_pcl_files_agree_with_open3d(data_dir: Path) -> None:
    folder = data_dir / "scans" / "pcl"
    names = ["bun0", "bun01", "bun02", "bun03", "bun4", "bunny", "milk", "milk_color",
             "table_scene_mug_stereo_textured"]  # fmt: skip
    for name in names:
        path = folder / f"{name}.pcd"
        cloud = meshwright.io.load(path)
        reference = o3d.io.read_point_cloud(str(path))
        points = np.asarray(reference.points)
        finite = np.isfinite(points).all(axis=1)
        assert len(cloud) == finite.sum() > 0, name
        np.testing.assert_allclose(cloud.points, points[finite], rtol=0, atol=1e-7, err_msg=name)
        if reference.has_colors():
            colors = np.round(np.asarray(reference.colors)[finite] * 255)
            np.testing.assert_array_equal(cloud.colors, colors, err_msg=name)
    assert read_pcd(folder / "bun0.pcd").attributes["curvature"].shape == (397,)
    assert read_pcd(folder / "bun01.pcd").meta["pcd_version"] == ".5"


def test_organised_stereo_table_scene(data_dir: Path) -> None:
    cloud = read_pcd(data_dir / "scans" / "pcl" / "table_scene_mug_stereo_textured.pcd")
    assert cloud.meta["grid_shape"] == (480, 640)
    assert cloud.meta["pcd_data"] == "binary_compressed"
    assert len(cloud) == 209280  # finite points of the 307,200
    pixel = cloud.attributes["pixel_index"]
    assert pixel.dtype == np.int64 and np.all(np.diff(pixel) > 0) and pixel.max() < 640 * 480
    assert cloud.colors is not None


def test_image_only_pcd_is_refused(data_dir: Path) -> None:
    for name in ("stereo_left", "stereo_right"):
        with pytest.raises(FormatError, match=r"holds no x/y/z fields \(it has: rgba\)"):
            read_pcd(data_dir / "scans" / "pcl" / f"{name}.pcd")


def test_open3d_fragments(data_dir: Path) -> None:
    for name, count in (("cloud_bin_0", 3903), ("cloud_bin_1", 3458)):
        path = data_dir / "scans" / "open3d_fragments" / f"{name}.pcd"
        cloud = meshwright.io.load(path)
        reference = o3d.io.read_point_cloud(str(path))
        assert len(cloud) == count == len(reference.points)
        np.testing.assert_array_equal(cloud.points, np.asarray(reference.points))
        np.testing.assert_array_equal(cloud.normals, np.asarray(reference.normals))
        np.testing.assert_array_equal(cloud.colors, np.round(np.asarray(reference.colors) * 255))


def test_nonfinite_points_of_unorganised_clouds_are_dropped(tmp_path: Path) -> None:
    head = ("VERSION .7\nFIELDS x y z normal_x normal_y normal_z\nSIZE 4 4 4 4 4 4\n"
            "TYPE F F F F F F\nWIDTH 3\nPOINTS 3\nDATA ascii\n")  # fmt: skip
    (tmp_path / "n.pcd").write_text(head + "0 0 0 nan 0 1\nnan nan nan 0 0 1\n1 1 1 0 0 1\n")
    cloud = read_pcd(tmp_path / "n.pcd")
    assert len(cloud) == 2 and cloud.meta["dropped_nonfinite"] == 1
    assert cloud.normals.tolist() == [[0, 0, 0], [0, 0, 1]]
    assert "1 non-finite normals set to zero" in cloud.meta["warnings"]


def test_damaged_headers_and_data(tmp_path: Path) -> None:
    path = tmp_path / "c.pcd"
    with pytest.raises(FormatError, match="no such file"):
        read_pcd(path)
    path.write_bytes(encode_png(np.zeros((2, 2, 3), np.uint8)))
    with pytest.raises(FormatError, match=r"c\.pcd: not a PCD file"):
        meshwright.io.load(path)
    write_pcd(_cloud(), path)
    good = path.read_bytes()
    n = str(len(_cloud())).encode()
    huge = good.replace(b"WIDTH " + n, b"WIDTH 1000000000000").replace(
        b"POINTS " + n, b"POINTS 1000000000000"
    )
    cases = {
        good[:-10]: "truncated: 70 points of",
        huge: "1000000000000 points of",
        good.replace(b"POINTS " + n, b"POINTS 71"): "WIDTH 70 x HEIGHT 1 does not match POINTS 71",
        good.replace(b"SIZE 4", b"SIZE 3"): "unsupported TYPE F SIZE 3",
        good.replace(b"DATA binary", b"DATA zipped"): "DATA must be one of",
        good[: good.index(b"DATA")]: "no DATA line",
        good.replace(b"VIEWPOINT 1 2 3", b"VIEWPOINT 1 2"): "VIEWPOINT must be 7 numbers",
    }
    for data, message in cases.items():
        path.write_bytes(data)
        with pytest.raises(FormatError, match=message):
            read_pcd(path)
    write_pcd(_cloud(), path, data="binary_compressed")
    good = path.read_bytes()
    start = good.index(b"DATA binary_compressed\n") + len(b"DATA binary_compressed\n")
    claims_more = good[:start] + (2**31).to_bytes(4, "little") + good[start + 4 :]
    path.write_bytes(claims_more)
    with pytest.raises(FormatError, match="truncated: the compressed block needs"):
        read_pcd(path)
    damaged = bytearray(good)
    damaged[start + 8 : start + 40] = bytes(32)
    path.write_bytes(bytes(damaged))
    with pytest.raises(FormatError, match="corrupt compressed data"):
        read_pcd(path)


def test_writer_validates_its_input(tmp_path: Path) -> None:
    path = tmp_path / "x.pcd"
    with pytest.raises(ValidationError, match="`data` must be one of"):
        write_pcd(_cloud(), path, data="zip")
    with pytest.raises(ValidationError, match="`float_size` must be 4 or 8"):
        write_pcd(_cloud(), path, float_size=2)
    with pytest.raises(ValidationError, match="clashes"):
        write_pcd(PointCloud(np.zeros((1, 3)), attributes={"x": [1.0]}), path)
    bad_grid = PointCloud(np.zeros((2, 3)), attributes={"pixel_index": [0, 0]},
                          meta={"grid_shape": (2, 2)})  # fmt: skip
    with pytest.raises(ValidationError, match="same pixel twice"):
        write_pcd(bad_grid, path)
    with pytest.raises(ValidationError, match="must be a PointCloud"):
        write_pcd(np.zeros((2, 3)), path)  # type: ignore[arg-type]
    assert not path.exists()
