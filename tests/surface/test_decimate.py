"""Quadric decimation: face targets are met, the deviation stays small and is reported truly."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from meshwright.core.errors import DegenerateGeometryError, ValidationError
from meshwright.core.mesh import Mesh
from meshwright.surface.decimate import decimate
from meshwright.surface.topology import is_watertight


def coloured_sphere() -> Mesh:
    s = trimesh.creation.icosphere(subdivisions=5)
    v = np.asarray(s.vertices)
    colors = np.where(v > 0, 255, 0).astype(np.uint8)  # colour by octant
    return Mesh(
        v,
        np.asarray(s.faces),
        vertex_colors=colors,
        vertex_normals=v,
        vertex_attributes={"id": np.arange(len(v))},
        unit="m",
    )


def test_ratio_keeps_the_sphere() -> None:
    mesh = coloured_sphere()
    out, report = decimate(mesh, ratio=0.1)
    assert report.n_faces_in == 20480 and report.n_vertices_in == 10242
    assert out.n_faces == report.n_faces_out
    assert report.face_ratio == pytest.approx(0.1, abs=0.005)
    radial = np.abs(np.linalg.norm(out.vertices, axis=1) - 1.0)
    assert radial.max() < 6e-3  # quadric-optimal positions stay near the sphere: 4.4e-3
    # the reported deviation is the true one: original vertices to the new surface
    assert 0 < report.deviation["max"] < 0.01
    assert report.deviation["rms"] < report.deviation["max"]
    assert report.hausdorff >= report.deviation_back["max"]
    assert is_watertight(out.faces)
    assert out.unit == "m"
    # colours and attributes come from the nearest original vertex
    _, nearest = cKDTree(mesh.vertices).query(out.vertices)
    np.testing.assert_array_equal(out.vertex_colors, mesh.vertex_colors[nearest])
    np.testing.assert_array_equal(out.vertex_attributes["id"], nearest)
    assert out.vertex_normals is not None
    normal_dot = np.einsum("ij,ij->i", out.vertex_normals, out.vertices)
    assert normal_dot.min() > 0.99
    summary = report.to_dict()
    assert (
        summary["n_faces_out"] == out.n_faces
        and summary["from_reference"]["max"] > 0
        and summary["to_reference"]["max"] >= 0
    )


def test_target_faces_and_finer_means_closer() -> None:
    mesh = coloured_sphere()
    coarse, rep_coarse = decimate(mesh, target_faces=500)
    fine, rep_fine = decimate(mesh, target_faces=5000)
    assert abs(coarse.n_faces - 500) <= 10 and abs(fine.n_faces - 5000) <= 10
    assert rep_fine.deviation["max"] < rep_coarse.deviation["max"]
    # every vertex of the output is used by a face
    assert np.unique(coarse.faces).size == coarse.n_vertices


def test_open_border_can_be_kept() -> None:
    rng = np.random.default_rng(0)
    y, x = np.mgrid[0:40, 0:40].astype(float)
    v = np.stack([x.ravel(), y.ravel(), 0.01 * rng.normal(size=x.size)], axis=1)
    idx = np.arange(1600).reshape(40, 40)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, d = idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    mesh = Mesh(v, np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)]))
    out, _ = decimate(mesh, ratio=0.2)
    border = np.concatenate([idx[0], idx[-1], idx[:, 0], idx[:, -1]])
    kept = cKDTree(out.vertices).query(mesh.vertices[border])[0]
    np.testing.assert_allclose(kept, 0.0, atol=1e-12)


def test_bad_input() -> None:
    mesh = coloured_sphere()
    with pytest.raises(ValidationError, match="exactly one"):
        decimate(mesh)
    with pytest.raises(ValidationError, match="exactly one"):
        decimate(mesh, ratio=0.5, target_faces=10)
    with pytest.raises(ValidationError, match="ratio"):
        decimate(mesh, ratio=1.0)
    with pytest.raises(ValidationError, match=r"target_faces.*20480 faces"):
        decimate(mesh, target_faces=20480)
    with pytest.raises(ValidationError, match="aggressiveness"):
        decimate(mesh, ratio=0.5, aggressiveness=11)
    with pytest.raises(ValidationError, match="empty face list"):
        decimate(Mesh(np.zeros((3, 3)), np.zeros((0, 3), np.int64)), ratio=0.5)
    fin = Mesh([*np.eye(3).tolist(), [1.0, 1, 1], [2, 2, 2]], [[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    with pytest.raises(DegenerateGeometryError, match="edge-manifold"):
        decimate(fin, target_faces=1)


@pytest.mark.slow
def test_bun_zipper_to_ten_percent(data_dir: Path) -> None:
    from meshwright.io import load

    mesh = load(data_dir / "scans" / "stanford_bunny" / "reconstruction" / "bun_zipper.ply")
    out, report = decimate(mesh, ratio=0.1)
    assert report.face_ratio == pytest.approx(0.1, abs=0.005)
    # metres; measured rms 0.16 mm, max 1.6 mm (ears' tips) for 69k -> 6.9k faces
    assert report.deviation["rms"] < 0.3e-3
    assert report.hausdorff < 3e-3
    assert out.n_vertices < 0.11 * mesh.n_vertices


@pytest.mark.slow
def test_open_range_scan_keeps_its_borders(data_dir: Path) -> None:
    from meshwright.io.range_grid import read_range_grid
    from meshwright.surface.grid_mesh import organised_grid_mesh

    grid = read_range_grid(data_dir / "scans" / "stanford_bunny" / "bun000.ply")
    spacing = float(np.nanmedian(np.linalg.norm(np.diff(grid, axis=1), axis=2)))
    mesh = organised_grid_mesh(grid, max_edge=3 * spacing)
    _, kept = decimate(mesh, ratio=0.2)
    _, free = decimate(mesh, ratio=0.2, preserve_border=False)
    # metres; measured max 0.54 mm (rms 0.07 mm) with the border kept, 9.5 mm without
    assert kept.face_ratio == pytest.approx(0.2, abs=0.01)
    assert kept.deviation["max"] < 1e-3 and kept.deviation["rms"] < 0.15e-3
    assert free.deviation["max"] > 5 * kept.deviation["max"]
