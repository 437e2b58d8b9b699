"""Text files cut inside their last line: never read as if whole.

A file that ends without a line break gets a note (its last line may be cut short); a last
line that provably does not fit the file's format (too few fields, fewer values than the header
declares) is dropped with a note or refused, never silently read.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from meshwright.core.errors import FormatError
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.io import load, save


def _mesh() -> Mesh:
    rng = np.random.default_rng(4)
    return Mesh(rng.normal(size=(500, 3)), rng.integers(0, 500, (431, 3)), unit="m")


def _cut(path: Path, n: int) -> Path:
    data = path.read_bytes()
    out = path.with_name("cut_" + path.name)
    out.write_bytes(data[:-n])
    return out


def _notes(obj: object) -> str:
    return " | ".join(getattr(obj, "meta", {}).get("warnings", []))


# -- PLY ----------------------------------------------------------------------------------------
def test_ply_face_cut_inside_its_last_number_is_noted(tmp_path: Path) -> None:
    """The issue's case: a face '3 435 423 430' cut to '3 435 423 4' parses, so only the missing
    line break tells: the reader must say so."""
    mesh = Mesh(np.random.default_rng(0).normal(size=(436, 3)), [[1, 2, 3], [435, 423, 430]])
    save(mesh, tmp_path / "m.ply", binary=False)
    assert (tmp_path / "m.ply").read_bytes().endswith(b"3 435 423 430\n")
    whole = load(tmp_path / "m.ply")
    assert "warnings" not in whole.meta
    back = load(_cut(tmp_path / "m.ply", 3))  # '3 435 423 4'
    assert isinstance(back, Mesh) and back.faces[-1].tolist() == [435, 423, 4]
    note = _notes(back)
    assert "does not end with a line break" in note and "'face' row 1" in note
    assert "'3 435 423 4'" in note


def test_ply_last_row_with_too_few_values_is_dropped_with_a_note(tmp_path: Path) -> None:
    mesh = _mesh()
    save(mesh, tmp_path / "m.ply", binary=False)
    back = load(_cut(tmp_path / "m.ply", 5))  # the last face keeps 2 of its 3 indices
    assert isinstance(back, Mesh) and back.n_faces == mesh.n_faces - 1
    np.testing.assert_array_equal(back.faces, mesh.faces[:-1])
    note = _notes(back)
    assert "the file ends inside its last line" in note and "dropped it" in note
    assert f"'face' row {mesh.n_faces - 1} of {mesh.n_faces} does not fit the header" in note


def test_ply_cut_vertex_rows_and_missing_rows(tmp_path: Path) -> None:
    cloud = PointCloud(np.random.default_rng(1).normal(size=(50, 3)))
    save(cloud, tmp_path / "c.ply", binary=False)
    text = (tmp_path / "c.ply").read_text()
    last = text.rstrip("\n").rsplit("\n", 1)[1]
    # cut inside the last coordinate: parses, noted
    (tmp_path / "a.ply").write_text(text[:-4])
    back = load(tmp_path / "a.ply")
    assert len(back) == 50 and "may be cut short" in _notes(back)
    # cut inside the last row (two of three values): dropped, noted
    (tmp_path / "b.ply").write_text(text[: len(text) - 1 - len(last.split()[-1]) - 1])
    back = load(tmp_path / "b.ply")
    assert len(back) == 49 and "'vertex' row 49 of 50 does not fit the header" in _notes(back)
    np.testing.assert_array_equal(back.points, cloud.points[:49])
    # whole rows missing: an error, not a shorter cloud
    (tmp_path / "c2.ply").write_text(text[: text.rfind(last) - 1])
    with pytest.raises(FormatError, match="truncated: 50 'vertex' rows need at least 50 lines"):
        load(tmp_path / "c2.ply")
    # lines beyond what the header declares are named, not read silently
    (tmp_path / "d.ply").write_text(text + "1 2 3\n")
    back = load(tmp_path / "d.ply")
    assert len(back) == 50 and "ignored 1 line after the 50 rows the header declares" in _notes(
        back
    )


# -- PCD ----------------------------------------------------------------------------------------
def test_pcd_ascii_last_row_checked_against_fields_and_points(tmp_path: Path) -> None:
    rng = np.random.default_rng(2)
    cloud = PointCloud(rng.normal(size=(40, 3)), normals=rng.normal(size=(40, 3)))
    save(cloud, tmp_path / "c.pcd", data="ascii", float_size=8)
    text = (tmp_path / "c.pcd").read_text()
    assert text.endswith("\n") and "warnings" not in load(tmp_path / "c.pcd").meta
    # the last value cut short: 6 values still, noted
    (tmp_path / "a.pcd").write_text(text[:-3])
    back = load(tmp_path / "a.pcd")
    assert len(back) == 40 and "(point 39) may be cut short" in _notes(back)
    # the last row with 4 of 6 values: dropped with a note
    last = text.rstrip("\n").rsplit("\n", 1)[1]
    keep = " ".join(last.split()[:4])
    (tmp_path / "b.pcd").write_text(text[: text.rfind(last)] + keep)
    back = load(tmp_path / "b.pcd")
    assert len(back) == 39
    assert "4 of the 6 values the FIELDS/COUNT declare): dropped it" in _notes(back)
    np.testing.assert_array_equal(back.points, cloud.points[:39])
    # rows missing: refused (POINTS says 40)
    (tmp_path / "c2.pcd").write_text(text[: text.rfind(last)])
    with pytest.raises(FormatError, match="truncated: POINTS 40 but only 39 rows"):
        load(tmp_path / "c2.pcd")
    # extra rows after POINTS: named
    (tmp_path / "d.pcd").write_text(text + last + "\n")
    assert "ignored 1 data line after POINTS 40" in _notes(load(tmp_path / "d.pcd"))


# -- OBJ ----------------------------------------------------------------------------------------
def test_obj_cut_last_lines(tmp_path: Path) -> None:
    mesh = _mesh()
    save(mesh, tmp_path / "m.obj")
    text = (tmp_path / "m.obj").read_text()
    last = text.rstrip("\n").rsplit("\n", 1)[1]
    assert last.startswith("f ")
    # the last index cut short: parses, noted
    (tmp_path / "a.obj").write_text(text[:-2])
    back = load(tmp_path / "a.obj")
    assert back.n_faces == mesh.n_faces and "may be cut short" in _notes(back)
    # the last face cut to two corners: dropped, in one note
    two = " ".join(last.split()[:3])
    (tmp_path / "b.obj").write_text(text[: text.rfind(last)] + two)
    back = load(tmp_path / "b.obj")
    assert back.n_faces == mesh.n_faces - 1
    assert "a face with 2 corners" in _notes(back) and "dropped it" in _notes(back)
    np.testing.assert_array_equal(back.faces, mesh.faces[:-1])


def test_obj_cut_corner_and_vertex_lines(tmp_path: Path) -> None:
    head = "v 0 0 0 1 0 0\nv 1 0 0 0 1 0\nv 0 1 0 0 0 1\nv 1 1 0 1 1 1\nvt 0 0\nvt 1 0\nvt 0 1\n"
    # 'f 1/1 2/2 3/' : the last corner lost its vt index
    (tmp_path / "a.obj").write_text(head + "f 1/1 2/2 4/3\nf 1/1 2/2 3/")
    back = load(tmp_path / "a.obj")
    assert isinstance(back, Mesh) and back.n_faces == 1 and back.uvs is not None
    assert "the last one '3/'" in _notes(back)
    # a last vertex with 5 of the 6 numbers of the others: dropped, colours kept for the rest
    (tmp_path / "b.obj").write_text(
        "v 0 0 0 1 0 0\nv 1 0 0 0 1 0\nv 0 1 0 0 0 1\nf 1 2 3\nv 1 1 0 1 1"
    )
    back = load(tmp_path / "b.obj")
    assert back.n_vertices == 3 and back.vertex_colors is not None
    assert "5 numbers where the 'v' line before it has 6" in _notes(back)
    # a last vertex cut to 2 numbers that a face uses: refused (the face names a lost vertex)
    (tmp_path / "c.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\nv 1 1")
    with pytest.raises(FormatError, match="face vertex index 4 is out of range"):
        load(tmp_path / "c.obj")


# -- XYZ ----------------------------------------------------------------------------------------
def test_xyz_last_line_field_count_against_the_others(tmp_path: Path) -> None:
    rows = "\n".join(f"{i}.25 {i}.5 {i}.75" for i in range(30))
    (tmp_path / "a.xyz").write_text(rows)  # the last value may be cut: noted
    back = load(tmp_path / "a.xyz")
    assert len(back) == 30 and "its last line (line 30) may be cut short: '29.25 29.5 29.75'" in (
        _notes(back)
    )
    (tmp_path / "b.xyz").write_text(rows + "\n30.25 30")  # 2 of 3 fields: skipped, said why
    back = load(tmp_path / "b.xyz")
    assert len(back) == 30 and back.meta["skipped_line_numbers"] == [31]
    assert "line 31: the file ends inside it (no line break; expected 3 fields, got 2)" in _notes(
        back
    )
    (tmp_path / "c.xyz").write_text(rows + "\n")
    assert load(tmp_path / "c.xyz").meta["warnings"] == []


def test_gym_ball_scan_names_its_cut_last_line(data_dir: Path) -> None:
    path = data_dir / "scans" / "known_geometry" / "Gym_Ball_iPad_1.xyz"
    pc = load(path)
    assert len(pc) == 35_935 and pc.meta["skipped_line_numbers"] == [35_936]
    assert "line 35936: the file ends inside it (no line break; expected 3 fields, got 1)" in (
        _notes(pc)
    )
