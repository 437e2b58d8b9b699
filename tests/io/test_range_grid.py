"""Cyberware range-grid PLY reader: real Stanford scans, synthetic grids, corrupt files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from meshwright.core.errors import FormatError, MeshwrightError
from meshwright.core.pointcloud import PointCloud
from meshwright.io.ply import read_ply
from meshwright.io.range_grid import range_grid_shape, read_range_grid


def _write_grid_ply(
    path: Path,
    points: np.ndarray,
    cells: list[int],
    *,
    rows: int,
    cols: int,
    binary: bool = False,
    info: bool = True,
) -> Path:
    """A minimal Cyberware PLY: the vertices and, per cell (file order), -1 or a vertex index."""
    head = ["ply", f"format {'binary_little_endian' if binary else 'ascii'} 1.0"]
    if info:
        head += [f"obj_info num_cols {cols}", f"obj_info num_rows {rows}"]
    head += [
        f"element vertex {len(points)}",
        "property float x",
        "property float y",
        "property float z",
        f"element range_grid {len(cells)}",
        "property list uchar int vertex_indices",
        "end_header",
    ]
    header = ("\n".join(head) + "\n").encode("ascii")
    if binary:
        body = points.astype("<f4").tobytes()
        for c in cells:
            body += b"\x00" if c < 0 else b"\x01" + np.int32(c).astype("<i4").tobytes()
    else:
        lines = [" ".join(f"{v:.6g}" for v in p) for p in points]
        lines += ["0" if c < 0 else f"1 {c}" for c in cells]
        body = ("\n".join(lines) + "\n").encode("ascii")
    path.write_bytes(header + body)
    return path


def _small_case() -> tuple[np.ndarray, list[int], np.ndarray]:
    """A 2 x 3 grid (file rows bottom first) with one hole; and the expected top-first grid."""
    # file row 0 (bottom, y=0): cells 0..2; file row 1 (top, y=1): cells 3..5; cell 4 empty
    pts = np.array([[0, 0, 0], [1, 0, 0.5], [2, 0, 0], [0, 1, 0], [2, 1, 1]], dtype=np.float64)
    cells = [0, 1, 2, 3, -1, 4]
    expected = np.full((2, 3, 3), np.nan)
    expected[1] = pts[:3]
    expected[0, 0], expected[0, 2] = pts[3], pts[4]
    return pts, cells, expected


@pytest.mark.parametrize("binary", [False, True])
def test_small_grid_is_read_top_row_first(tmp_path: Path, binary: bool) -> None:
    pts, cells, expected = _small_case()
    path = _write_grid_ply(tmp_path / "g.ply", pts, cells, rows=2, cols=3, binary=binary)
    grid = read_range_grid(path)
    assert grid.shape == (2, 3, 3)
    assert grid.dtype == np.float64
    np.testing.assert_array_equal(np.isnan(grid), np.isnan(expected))
    np.testing.assert_array_equal(grid[np.isfinite(grid)], expected[np.isfinite(expected)])


def test_bunny_scan_grid_holds_every_vertex_not_mirrored(data_dir: Path) -> None:
    path = data_dir / "scans" / "stanford_bunny" / "bun000.ply"
    grid = read_range_grid(path)
    cloud = read_ply(path)
    assert isinstance(cloud, PointCloud)
    valid = np.isfinite(grid).all(axis=2)
    assert grid.shape == (400, 512, 3)
    assert int(valid.sum()) == len(cloud) == 40256
    # every vertex exactly once: sorted rows agree with the PLY's vertices
    got = grid[valid]
    order_got = np.lexsort(got.T)
    order_ply = np.lexsort(cloud.points.T)
    np.testing.assert_array_equal(got[order_got], cloud.points[order_ply])
    # image-like: columns run +x (0.5 mm Cyberware step), rows run down (-y)
    d_col = np.nanmedian(grid[:, 1:] - grid[:, :-1], axis=(0, 1))
    d_row = np.nanmedian(grid[1:] - grid[:-1], axis=(0, 1))
    assert d_col[0] == pytest.approx(0.0005, abs=1e-6)
    assert d_row[1] < 0


def test_shape_from_obj_info() -> None:
    assert range_grid_shape(["is_cyberware_data 1", "num_cols 512", "num_rows 400"]) == (400, 512)
    with pytest.raises(FormatError, match="num_rows"):
        range_grid_shape(["num_cols 512"])
    with pytest.raises(FormatError, match="positive integer"):
        range_grid_shape(["num_cols 0", "num_rows 4"])


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda t: t.replace("obj_info num_cols 3\n", ""), "num_cols"),
        (lambda t: t.replace("num_cols 3", "num_cols 4"), "num_rows x num_cols"),
        (lambda t: t.replace("1 4\n", "1 9\n"), "indices in"),
        (lambda t: t.replace("1 4\n", "1 3\n"), "more than one cell"),
        (lambda t: t.replace("1 4\n", "2 4 3\n"), "holds 0 or 1"),
        (lambda t: t.replace("1 4\n", ""), "truncated"),
        (lambda t: t.replace("2 0 0\n", "nan 0 0\n", 1), "non-finite"),
        (lambda t: t.replace("element range_grid", "element other_grid"), "no 'range_grid'"),
        (lambda t: t.replace("1 4\n", "1 x\n"), "malformed"),
        (lambda t: t.replace("end_header", "end_head"), "end_header"),
    ],
)
def test_corrupt_files_raise_format_error(tmp_path: Path, mutate: object, message: str) -> None:
    pts, cells, _ = _small_case()
    path = _write_grid_ply(tmp_path / "g.ply", pts, cells, rows=2, cols=3)
    path.write_text(mutate(path.read_text()))  # type: ignore[operator]
    with pytest.raises(FormatError, match=message) as info:
        read_range_grid(path)
    assert info.value.path == path


def test_truncated_binary_and_missing_file(tmp_path: Path) -> None:
    pts, cells, _ = _small_case()
    path = _write_grid_ply(tmp_path / "g.ply", pts, cells, rows=2, cols=3, binary=True)
    path.write_bytes(path.read_bytes()[:-3])
    with pytest.raises(FormatError):
        read_range_grid(path)
    with pytest.raises(MeshwrightError, match="no such file"):
        read_range_grid(tmp_path / "missing.ply")


@settings(suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    binary=st.booleans(),
    edits=st.lists(st.tuples(st.integers(0, 10_000), st.integers(0, 255)), min_size=1, max_size=6),
    cut=st.integers(0, 10_000),
)
def test_corrupted_bytes_raise_only_format_error(
    tmp_path: Path, binary: bool, edits: list[tuple[int, int]], cut: int
) -> None:
    pts, cells, _ = _small_case()
    path = _write_grid_ply(tmp_path / "g.ply", pts, cells, rows=2, cols=3, binary=binary)
    data = bytearray(path.read_bytes())
    for pos, value in edits:
        data[pos % len(data)] = value
    data = data[: max(1, len(data) - cut % 8)]
    path.write_bytes(bytes(data))
    try:
        grid = read_range_grid(path)
    except FormatError:
        return
    assert grid.ndim == 3 and grid.shape[2] == 3
    valid = np.isfinite(grid).all(axis=2)
    assert np.isfinite(grid[valid]).all()
