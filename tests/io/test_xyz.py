"""XYZ / CSV / TXT / PTS: real files, dialects, headers, layouts, skip reports, round trips."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from meshwright.core import FormatError, PointCloud, ValidationError
from meshwright.io import load, save
from meshwright.io.xyz import read_xyz, write_xyz


def _write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


def _cloud(n: int = 50, seed: int = 0) -> PointCloud:
    rng = np.random.default_rng(seed)
    normals = rng.normal(size=(n, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return PointCloud(
        rng.normal(size=(n, 3)) * [1e-3, 10.0, 1e5],
        rng.integers(0, 256, (n, 3)),
        normals,
        {"intensity": rng.uniform(0, 4000, n), "label": rng.integers(-5, 5, n)},
        "m",
    )


# -- real data --------------------------------------------------------------------------------
def test_gym_ball_truncated_last_line_is_skipped_and_reported(data_dir: Path) -> None:
    path = data_dir / "scans" / "known_geometry" / "Gym_Ball_iPad_1.xyz"
    pc = read_xyz(path, unit="m")
    # 35,935 complete lines ("35,935 points" in the data README) plus the truncated line
    # 35,936 ("-0.1959", no newline).
    assert len(pc) == 35_935
    assert pc.meta["skipped_lines"] == 1
    assert pc.meta["skipped_line_numbers"] == [35_936]
    (sentence,) = pc.meta["warnings"]
    assert "skipped 1 malformed line of 35936" in sentence and "line 35936" in sentence
    assert pc.unit == "m" and pc.meta["columns"] == ["x", "y", "z"]
    np.testing.assert_allclose(pc.points[0], [-0.06173386, -0.6100867, 0.6957234])
    np.testing.assert_allclose(pc.points[-1], [0.1023725, -0.5919481, 0.5770798])
    # an iPad LiDAR scan of a room corner: a few metres across
    assert np.all(np.ptp(pc.points, axis=0) < 10.0)


def test_sample_xyz_reads_cleanly(data_dir: Path) -> None:
    pc = read_xyz(data_dir / "scans" / "known_geometry" / "sample.xyz")
    assert len(pc) == 9664 and pc.meta["skipped_lines"] == 0 and pc.meta["warnings"] == []
    np.testing.assert_allclose(pc.points[0], [-0.429714, 0.325184, -1.1048])
    assert pc.colors is None and pc.normals is None and dict(pc.attributes) == {}


# -- round trips ------------------------------------------------------------------------------
@pytest.mark.parametrize("delimiter", [" ", "\t", ",", ";"])
def test_round_trip_is_exact(tmp_path: Path, delimiter: str) -> None:
    pc = _cloud()
    path = tmp_path / "a.xyz"
    write_xyz(pc, path, delimiter=delimiter)
    back = read_xyz(path, unit="m")
    assert back.meta["columns"] == [
        "x",
        "y",
        "z",
        "r",
        "g",
        "b",
        "nx",
        "ny",
        "nz",
        "intensity",
        "label",
    ]
    np.testing.assert_array_equal(back.points, pc.points)
    np.testing.assert_array_equal(back.colors, pc.colors)
    np.testing.assert_array_equal(back.normals, pc.normals)
    np.testing.assert_array_equal(back.attributes["intensity"], pc.attributes["intensity"])
    np.testing.assert_array_equal(back.attributes["label"], pc.attributes["label"])
    assert back.meta["skipped_lines"] == 0


def test_plain_points_write_without_header_and_registry_dispatch(tmp_path: Path) -> None:
    pc = PointCloud(np.array([[0.1, 0.2, 0.3], [1e-300, -5.0, 7e12]]))
    save(pc, tmp_path / "p.xyz")
    assert (tmp_path / "p.xyz").read_text() == "0.1 0.2 0.3\n1e-300 -5.0 7000000000000.0\n"
    for suffix in (".xyz", ".txt", ".pts", ".csv"):
        save(pc, tmp_path / f"q{suffix}")
        np.testing.assert_array_equal(load(tmp_path / f"q{suffix}").points, pc.points)
    assert (tmp_path / "q.csv").read_text().splitlines()[0] == "x,y,z"


def test_multi_column_attribute_is_flattened(tmp_path: Path) -> None:
    pc = PointCloud(np.zeros((2, 3)), attributes={"cov": np.arange(18.0).reshape(2, 3, 3)})
    write_xyz(pc, tmp_path / "c.csv", delimiter=",")
    back = read_xyz(tmp_path / "c.csv")
    assert [f"cov_{k}" for k in range(9)] == back.meta["columns"][3:]
    np.testing.assert_array_equal(back.attributes["cov_4"], [4.0, 13.0])


# -- dialects and headers ---------------------------------------------------------------------
def test_csv_header_names_map_to_fields(tmp_path: Path) -> None:
    path = _write(
        tmp_path / "h.csv",
        "X,Y,Z,Red,Green,Blue,Intensity,Nx,Ny,Nz,Temperature °C\n"
        "1,2,3,255,0,10,100,0,0,1,21.5\n"
        "4,5,6,0,128,20,200,1,0,0,22.5\n",
    )
    pc = read_xyz(path)
    np.testing.assert_array_equal(pc.points, [[1, 2, 3], [4, 5, 6]])
    np.testing.assert_array_equal(pc.colors, [[255, 0, 10], [0, 128, 20]])
    np.testing.assert_array_equal(pc.normals, [[0, 0, 1], [1, 0, 0]])
    np.testing.assert_array_equal(pc.attributes["intensity"], [100, 200])
    np.testing.assert_array_equal(pc.attributes["temperature_c"], [21.5, 22.5])
    assert pc.meta["delimiter"] == ","


def test_semicolon_with_decimal_comma(tmp_path: Path) -> None:
    pc = read_xyz(_write(tmp_path / "eu.csv", "1,5;2,25;-3,0\n4;5,5;6\n"))
    np.testing.assert_array_equal(pc.points, [[1.5, 2.25, -3.0], [4, 5.5, 6]])
    assert pc.meta["delimiter"] == ";" and pc.meta["decimal_comma"] is True


def test_tabs_and_mixed_whitespace(tmp_path: Path) -> None:
    pc = read_xyz(_write(tmp_path / "t.txt", "1\t2\t3\r\n  4 \t 5   6\r\n"))
    np.testing.assert_array_equal(pc.points, [[1, 2, 3], [4, 5, 6]])


def test_cloudcompare_comment_header(tmp_path: Path) -> None:
    pc = read_xyz(_write(tmp_path / "cc.txt", "//X,Y,Z,R,G,B\n1,2,3,10,20,30\n"))
    np.testing.assert_array_equal(pc.colors, [[10, 20, 30]])


def test_unit_float_colours_are_scaled(tmp_path: Path) -> None:
    pc = read_xyz(_write(tmp_path / "f.xyz", "x y z r g b\n0 0 0 1.0 0.5 0.0\n1 1 1 0.2 0.4 0.6\n"))
    np.testing.assert_array_equal(pc.colors, [[255, 128, 0], [51, 102, 153]])
    assert pc.meta["color_scale"] == "0-1"


def test_sixteen_bit_colours_are_reduced(tmp_path: Path) -> None:
    pc = read_xyz(_write(tmp_path / "c16.xyz", "x y z r g b\n0 0 0 65535 257 0\n"))
    np.testing.assert_array_equal(pc.colors, [[255, 1, 0]])


def test_negative_colour_is_a_format_error(tmp_path: Path) -> None:
    with pytest.raises(FormatError, match=r"colour columns hold values in \[-1"):
        read_xyz(_write(tmp_path / "bad.xyz", "x y z r g b\n0 0 0 -1 0 0\n"))


def test_header_without_xyz_names_falls_back_with_a_warning(tmp_path: Path) -> None:
    pc = read_xyz(_write(tmp_path / "enh.csv", "east,north,height\n1,2,3\n"))
    np.testing.assert_array_equal(pc.points, [[1, 2, 3]])
    assert any("first three columns" in w for w in pc.meta["warnings"])


# -- header-less layouts ----------------------------------------------------------------------
def test_guessed_layouts(tmp_path: Path) -> None:
    rgb = read_xyz(_write(tmp_path / "a.xyz", "0 0 0 255 10 0\n1 1 1 3 4 5\n"))
    assert rgb.meta["columns"] == ["x", "y", "z", "r", "g", "b"]
    nrm = read_xyz(_write(tmp_path / "b.xyz", "0 0 0 0.6 0.8 0\n1 1 1 0 0 -1\n"))
    assert nrm.meta["columns"] == ["x", "y", "z", "nx", "ny", "nz"] and nrm.colors is None
    inten = read_xyz(_write(tmp_path / "c.xyz", "0 0 0 17\n1 1 1 -3\n"))
    np.testing.assert_array_equal(inten.attributes["intensity"], [17, -3])
    both = read_xyz(_write(tmp_path / "d.xyz", "0 0 0 9 8 7 0 1 0 5\n1 1 1 1 2 3 1 0 0 6\n"))
    assert both.meta["columns"] == ["x", "y", "z", "r", "g", "b", "nx", "ny", "nz", "col9"]


def test_pts_count_line_and_layout(tmp_path: Path) -> None:
    path = _write(tmp_path / "s.pts", "2\n1 2 3 -1200 10 20 30\n4 5 6 800 40 50 60\n")
    pc = read_xyz(path)
    assert pc.meta["columns"] == ["x", "y", "z", "intensity", "r", "g", "b"]
    np.testing.assert_array_equal(pc.attributes["intensity"], [-1200, 800])
    np.testing.assert_array_equal(pc.colors, [[10, 20, 30], [40, 50, 60]])
    assert pc.meta["skipped_lines"] == 0 and pc.meta["warnings"] == []
    short = read_xyz(_write(tmp_path / "t.pts", "3\n1 2 3 0 1 2 3\n"))
    assert short.meta["warnings"] == ["line 1 declares 3 points; read 1"]


def test_explicit_columns_override(tmp_path: Path) -> None:
    path = _write(tmp_path / "o.txt", "7 1 2 3 9\n8 4 5 6 9\n")
    pc = read_xyz(path, columns=["id", "x", "y", "z", "skip"])
    np.testing.assert_array_equal(pc.points, [[1, 2, 3], [4, 5, 6]])
    assert list(pc.attributes) == ["id"]
    with pytest.raises(ValidationError, match="must name x, y and z"):
        read_xyz(path, columns=["a", "b", "c"])
    with pytest.raises(ValidationError, match="names 6 fields but the rows have 5"):
        read_xyz(path, columns=["x", "y", "z", "a", "b", "c"])
    with pytest.raises(ValidationError, match="`delimiter`"):
        read_xyz(path, delimiter="|")


# -- tolerance --------------------------------------------------------------------------------
def test_malformed_lines_are_counted_with_numbers(tmp_path: Path) -> None:
    lines = ["# scanner export", "0 0 0"]
    lines += ["1 2", "1 2 x", "nan 0 0", "", "3 3 3", "4 4 4 4", "5 5 5"]
    pc = read_xyz(_write(tmp_path / "m.xyz", "\n".join(lines) + "\n"))
    np.testing.assert_array_equal(pc.points, [[0, 0, 0], [3, 3, 3], [5, 5, 5]])
    assert pc.meta["skipped_lines"] == 4
    assert pc.meta["skipped_line_numbers"] == [3, 4, 5, 8]
    assert pc.meta["warnings"][0].startswith(
        "skipped 4 malformed lines of 9 (first few: 3, 4, 5, 8)"
    )


@pytest.mark.parametrize(
    ("content", "match"),
    [
        (b"", "no point line"),
        (b"\n\n# only comments\n", "no point line"),
        (b"1 2\n3 4\n", "no point line"),
        (b"x y z\nfoo bar baz\n", "no valid point line"),
        (b"1 2 3\x00\x01\x02", "binary data"),
        (b"inf 0 0\n", "no valid point line"),
    ],
)
def test_unreadable_files_raise_format_error(tmp_path: Path, content: bytes, match: str) -> None:
    path = tmp_path / "bad.xyz"
    path.write_bytes(content)
    with pytest.raises(FormatError, match=match) as info:
        read_xyz(path)
    assert str(path) in str(info.value)


def test_missing_file_and_non_utf8(tmp_path: Path) -> None:
    with pytest.raises(FormatError, match="cannot read"):
        read_xyz(tmp_path / "nope.xyz")
    path = tmp_path / "latin.xyz"
    path.write_bytes(b"1 2 3\n4 5 \xe96\n")
    pc = read_xyz(path)
    assert len(pc) == 1 and pc.meta["skipped_line_numbers"] == [2]


def test_writer_validates(tmp_path: Path) -> None:
    with pytest.raises(ValidationError, match="PointCloud"):
        write_xyz(np.zeros((3, 3)), tmp_path / "a.xyz")  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="delimiter"):
        write_xyz(PointCloud(np.zeros((1, 3))), tmp_path / "a.xyz", delimiter="|")
    bad = PointCloud(np.zeros((1, 3)), attributes={"a b": np.zeros(1)})
    with pytest.raises(ValidationError, match="column name"):
        write_xyz(bad, tmp_path / "a.xyz")
    assert not list(tmp_path.iterdir())
