"""LAS / LAZ: round trips within the scale, field mapping, units, errors."""

from __future__ import annotations

from pathlib import Path

import laspy
import numpy as np
import pytest
from laspy.vlrs.known import GeoKeyDirectoryVlr, WktCoordinateSystemVlr

from meshwright.core import FormatError, PointCloud, ValidationError
from meshwright.io import load, save
from meshwright.io.las import read_las, write_las


def _cloud(n: int = 500, unit: str | None = "m", seed: int = 1) -> PointCloud:
    rng = np.random.default_rng(seed)
    normals = rng.normal(size=(n, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return PointCloud(
        rng.uniform(-40, 40, (n, 3)) + np.array([612_345.0, 5_432_100.0, 250.0]),
        rng.integers(0, 256, (n, 3)),
        normals,
        {
            "intensity": rng.integers(0, 65536, n).astype(np.uint16),
            "classification": rng.integers(0, 32, n).astype(np.uint8),
            "gps_time": rng.uniform(0, 6e5, n),
            "confidence": rng.uniform(0, 1, n).astype(np.float32),
            "segment": rng.integers(-1000, 1000, n).astype(np.int32),
            "sigma": rng.uniform(0, 1e-3, (n, 3)),
        },
        unit,
    )


@pytest.mark.parametrize("suffix", [".las", ".laz"])
def test_round_trip_within_scale(tmp_path: Path, suffix: str) -> None:
    pc = _cloud()
    path = tmp_path / f"c{suffix}"
    write_las(pc, path)
    back = read_las(path)
    assert back.meta["scales"] == [1e-4, 1e-4, 1e-4] and back.meta["las_version"] == "1.4"
    assert np.abs(back.points - pc.points).max() <= 0.5e-4 + 1e-9  # 0.1 mm grid
    np.testing.assert_array_equal(back.colors, pc.colors)
    np.testing.assert_array_equal(back.normals, pc.normals)
    assert set(back.attributes) == set(pc.attributes)
    for name, values in pc.attributes.items():
        np.testing.assert_array_equal(back.attributes[name], values)
        assert back.attributes[name].dtype == values.dtype
    assert back.unit == "m"


def test_laz_is_compressed(tmp_path: Path) -> None:
    pc = _cloud(2000)
    write_las(pc, tmp_path / "c.las")
    write_las(pc, tmp_path / "c.laz")
    with laspy.open(tmp_path / "c.laz") as reader:
        assert reader.header.are_points_compressed
    with laspy.open(tmp_path / "c.las") as reader:
        assert not reader.header.are_points_compressed
    assert (tmp_path / "c.laz").stat().st_size < (tmp_path / "c.las").stat().st_size


def test_millimetre_cloud_keeps_unit_and_0p1mm(tmp_path: Path) -> None:
    rng = np.random.default_rng(2)
    pc = PointCloud(rng.uniform(0, 5000, (100, 3)), unit="mm")
    save(pc, tmp_path / "mm.las")
    back = load(tmp_path / "mm.las")
    assert back.unit == "mm" and back.meta["scales"] == [0.1, 0.1, 0.1]
    assert np.abs(back.points - pc.points).max() <= 0.05 + 1e-9
    assert back.colors is None and back.normals is None and dict(back.attributes) == {}


def test_explicit_finer_scale_and_too_large_span(tmp_path: Path) -> None:
    pc = PointCloud(np.array([[0.0, 0.0, 0.0], [1.23456789, 2.0, 3.0]]), unit="m")
    write_las(pc, tmp_path / "f.las", scale=1e-8)
    assert np.abs(read_las(tmp_path / "f.las").points - pc.points).max() <= 0.5e-8
    wide = PointCloud(np.array([[0.0, 0.0, 0.0], [1e6, 0.0, 0.0]]), unit="m")
    with pytest.raises(ValidationError, match="coarser `scale=`"):
        write_las(wide, tmp_path / "w.las")
    write_las(wide, tmp_path / "w.las", scale=1e-3)
    np.testing.assert_allclose(read_las(tmp_path / "w.las").points, wide.points, atol=5e-4)
    with pytest.raises(ValidationError, match="unit 'furlong' is unknown"):
        write_las(pc.replace(unit="furlong"), tmp_path / "u.las")


def _laspy_file(path: Path, rgb: np.ndarray, *, vlrs: list | None = None) -> None:
    header = laspy.LasHeader(point_format=3, version="1.2")
    header.scales = np.array([0.01, 0.01, 0.01])
    for vlr in vlrs or []:
        header.vlrs.append(vlr)
    las = laspy.LasData(header)
    las.x = np.array([1.0, 2.0])
    las.y = np.array([3.0, 4.0])
    las.z = np.array([5.0, 6.0])
    las.red, las.green, las.blue = rgb.T
    las.write(path)


def test_colour_conventions_of_other_writers(tmp_path: Path) -> None:
    c = np.array([[255, 0, 17], [1, 128, 254]], dtype=np.uint16)
    for factor in (256, 257):
        _laspy_file(tmp_path / f"x{factor}.las", c * factor)
        np.testing.assert_array_equal(read_las(tmp_path / f"x{factor}.las").colors, c)
    _laspy_file(tmp_path / "x1.las", c)  # 8-bit values in the 16-bit fields
    back = read_las(tmp_path / "x1.las")
    np.testing.assert_array_equal(back.colors, c)
    # all-zero intensity / classification / gps_time are not reported as attributes
    assert dict(back.attributes) == {} and back.meta["point_format"] == 3


def test_unit_from_geokeys_and_wkt(tmp_path: Path) -> None:
    rgb = np.zeros((2, 3), dtype=np.uint16)
    geo = GeoKeyDirectoryVlr()
    geo.geo_keys_header.number_of_keys = 1
    geo.geo_keys[0].id = 3076
    geo.geo_keys[0].count = 1
    geo.geo_keys[0].value_offset = 9002
    _laspy_file(tmp_path / "ft.las", rgb, vlrs=[geo])
    assert read_las(tmp_path / "ft.las").unit == "ft"
    wkt = WktCoordinateSystemVlr(
        'PROJCS["NAD83 / x (ftUS)",GEOGCS["NAD83",UNIT["degree",0.0174532925199433]],'
        'UNIT["US survey foot",0.304800609601219]]'
    )
    _laspy_file(tmp_path / "us.las", rgb, vlrs=[wkt])
    assert read_las(tmp_path / "us.las").unit == "us_ft"
    _laspy_file(tmp_path / "none.las", rgb)
    assert read_las(tmp_path / "none.las").unit == "m"


def test_empty_cloud_round_trip(tmp_path: Path) -> None:
    write_las(PointCloud(np.zeros((0, 3)), unit="m"), tmp_path / "e.las")
    back = read_las(tmp_path / "e.las")
    assert len(back) == 0 and back.unit == "m"


def test_writer_rejects_values_las_cannot_hold(tmp_path: Path) -> None:
    pts = np.zeros((2, 3))
    with pytest.raises(ValidationError, match=r"`intensity` must hold integers in \[0, 65535\]"):
        write_las(PointCloud(pts, attributes={"intensity": [1.0, 70000.0]}), tmp_path / "a.las")
    with pytest.raises(ValidationError, match=r"`classification` must hold integers"):
        write_las(PointCloud(pts, attributes={"classification": [0.5, 1]}), tmp_path / "a.las")
    with pytest.raises(ValidationError, match="extra bytes hold"):
        write_las(PointCloud(pts, attributes={"m": np.zeros((2, 4))}), tmp_path / "a.las")
    for name in ("x" * 40, "return_number", "NormalX"):
        with pytest.raises(ValidationError, match="extra-bytes name"):
            write_las(PointCloud(pts, attributes={name: np.zeros(2)}), tmp_path / "a.las")
    with pytest.raises(ValidationError, match="PointCloud"):
        write_las(pts, tmp_path / "a.las")  # type: ignore[arg-type]
    assert not list(tmp_path.iterdir())


def test_corrupt_and_truncated_files(tmp_path: Path) -> None:
    write_las(_cloud(50), tmp_path / "ok.laz")
    data = (tmp_path / "ok.laz").read_bytes()
    for name, content in [
        ("empty.las", b""),
        ("text.las", b"x y z\n1 2 3\n"),
        ("head.laz", data[:200]),
        ("cut.laz", data[: len(data) - 300]),
    ]:
        (tmp_path / name).write_bytes(content)
        with pytest.raises(FormatError) as info:
            read_las(tmp_path / name)
        assert name in str(info.value)
