"""Hole filling: punched spheres close on the sphere, borders stay open, limits are reported."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from meshwright.core.errors import DegenerateGeometryError, MeshwrightError, ValidationError
from meshwright.core.mesh import Mesh
from meshwright.surface.holes import fill_holes
from meshwright.surface.topology import (
    boundary_loops,
    euler_characteristic,
    is_edge_manifold,
    is_watertight,
    non_manifold_vertices,
)

HOLE_CENTRES = np.array([[1.0, 0, 0], [0, 1, 0], [0, 0, -1], [-0.6, -0.6, 0.52]])
HOLE_RADII = (0.15, 0.3, 0.45, 0.2)


def punched_sphere(subdivisions: int = 4) -> Mesh:
    """Unit icosphere with four holes of different sizes, coloured and with attributes."""
    s = trimesh.creation.icosphere(subdivisions=subdivisions)
    v, f = np.asarray(s.vertices), np.asarray(s.faces)
    centres = HOLE_CENTRES / np.linalg.norm(HOLE_CENTRES, axis=1, keepdims=True)
    fc = v[f].mean(axis=1)
    drop = np.zeros(len(f), dtype=bool)
    for c, r in zip(centres, HOLE_RADII, strict=True):
        drop |= np.linalg.norm(fc - c, axis=1) < r
    kept = f[~drop]
    return Mesh(
        v,
        kept,
        vertex_colors=np.tile(np.array([10, 200, 30], np.uint8), (len(v), 1)),
        vertex_attributes={"id": np.arange(len(v), dtype=np.int64), "w": np.ones(len(v))},
        face_attributes={"label": np.full(len(kept), 7, dtype=np.int32)},
        unit="m",
    )


def grid_mesh(rows: int, cols: int, *, z: float = 0.0) -> Mesh:
    y, x = np.mgrid[0:rows, 0:cols].astype(float)
    v = np.stack([x.ravel(), y.ravel(), np.full(x.size, z)], axis=1)
    idx = np.arange(rows * cols).reshape(rows, cols)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, d = idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    f = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)])
    return Mesh(v, f)


def test_punched_sphere_is_closed_on_the_sphere() -> None:
    mesh = punched_sphere()
    assert len(boundary_loops(mesh.faces)) == 4
    out, report = fill_holes(mesh, keep_outer_border=False)
    assert (report.n_found, report.n_filled, report.n_left, report.n_borders) == (4, 4, 0, 0)
    assert all(h.method == "cdt" for h in report.holes)
    # the largest hole is far smaller than the sphere: by default it is no outer border either
    default, report_default = fill_holes(mesh)
    assert report_default.n_borders == 0
    np.testing.assert_array_equal(default.faces, out.faces)
    assert is_watertight(out.faces) and euler_characteristic(out.faces) == 2
    assert non_manifold_vertices(out.faces).size == 0
    new = out.vertices[mesh.n_vertices :]
    assert len(new) == sum(h.n_new_vertices for h in report.holes) > 100
    radial = np.abs(np.linalg.norm(new, axis=1) - 1.0)
    assert radial.max() < 0.02  # measured 0.008 (largest hole: radius 0.45)
    tm = out.to_trimesh()
    assert tm.is_winding_consistent
    assert tm.volume == pytest.approx(4.0 / 3.0 * np.pi, rel=0.01)
    # the original data is untouched and per-vertex data follows the new vertices
    np.testing.assert_array_equal(out.vertices[: mesh.n_vertices], mesh.vertices)
    np.testing.assert_array_equal(out.faces[: mesh.n_faces], mesh.faces)
    assert np.all(out.vertex_colors == [10, 200, 30])
    np.testing.assert_allclose(out.vertex_attributes["w"], 1.0)
    assert out.vertex_attributes["id"].dtype == np.int64
    assert out.face_attributes["label"][: mesh.n_faces].tolist() == [7] * mesh.n_faces
    assert np.all(out.face_attributes["label"][mesh.n_faces :] == 0)
    assert out.unit == "m"


def test_fairing_beats_a_flat_patch() -> None:
    mesh = punched_sphere()
    flat, _ = fill_holes(mesh, keep_outer_border=False, fair=False)
    faired, _ = fill_holes(mesh, keep_outer_border=False)
    err_flat = np.abs(np.linalg.norm(flat.vertices[mesh.n_vertices :], axis=1) - 1).max()
    err_fair = np.abs(np.linalg.norm(faired.vertices[mesh.n_vertices :], axis=1) - 1).max()
    assert err_flat > 0.08 and err_fair < err_flat / 5


def test_without_refinement_the_patch_uses_only_the_loop() -> None:
    mesh = punched_sphere(subdivisions=3)
    out, report = fill_holes(mesh, keep_outer_border=False, refine=False)
    assert out.n_vertices == mesh.n_vertices
    assert all(h.n_new_faces == h.n_edges - 2 for h in report.holes)
    assert is_watertight(out.faces) and euler_characteristic(out.faces) == 2


def test_outer_border_stays_open_and_limits_are_reported() -> None:
    grid = grid_mesh(30, 30)
    idx = np.arange(900).reshape(30, 30)
    small = np.any(grid.faces == idx[8, 8], axis=1)  # 6 edges
    large = np.isin(grid.faces, idx[15:25, 12:24]).all(axis=1)  # 2 * (9 + 11) = 40 edges
    mesh = grid.replace(faces=grid.faces[~(small | large)])
    out, report = fill_holes(mesh, max_hole_edges=20)
    assert [h.n_edges for h in report.holes] == [116, 40, 6]
    border, big, little = report.holes
    assert border.is_border and not border.filled and "border" in border.reason
    assert not big.filled and big.reason == "40 edges > max_hole_edges 20"
    assert little.filled and little.diameter == pytest.approx(np.sqrt(8.0))
    assert (report.n_found, report.n_filled, report.n_left) == (2, 1, 1)
    assert len(boundary_loops(out.faces)) == 2
    np.testing.assert_allclose(out.vertices[:, 2], 0.0, atol=1e-12)  # a flat hole stays flat
    by_diameter, rep2 = fill_holes(mesh, max_hole_diameter=5.0)
    assert rep2.n_filled == 1 and rep2.holes[1].reason.startswith("diameter 14.2127 >")
    everything, rep3 = fill_holes(mesh, keep_outer_border=False)
    # a disc whose outline is filled too becomes a closed (flat, two-sheet) surface
    assert rep3.n_filled == 3 and rep3.n_borders == 0
    assert is_watertight(everything.faces) and euler_characteristic(everything.faces) == 2
    summary = report.to_dict()
    assert summary["n_holes_left"] == 1 and summary["holes"][1]["filled"] is False
    assert by_diameter.n_faces == out.n_faces


@pytest.mark.parametrize("refine", [False, True])
def test_chord_that_already_exists_is_not_duplicated(refine: bool) -> None:
    # two triangles folded along a-c: the hole a-b-c-d would be closed most simply (and by
    # Delaunay) through the chord a-c, which the mesh already has
    a, b, c, d = [0.0, 0, 0], [1.0, 1.5, 0.5], [2.0, 0, 0], [1.0, -1.5, 0.5]
    mesh = Mesh(np.array([a, b, c, d]), np.array([[0, 2, 1], [0, 3, 2]]))
    out, report = fill_holes(mesh, keep_outer_border=False, refine=refine)
    assert report.n_filled == 1 and report.holes[0].n_new_vertices >= 1
    assert is_edge_manifold(out.faces)
    assert is_watertight(out.faces) and euler_characteristic(out.faces) == 2


def test_minimum_area_fallback_for_folded_loops(monkeypatch: pytest.MonkeyPatch) -> None:
    import meshwright.surface.holes as holes_module

    mesh = punched_sphere(subdivisions=3)
    # pretend every projection of every loop folds over (as on strongly curved scan borders)
    monkeypatch.setattr(holes_module, "_triangulate_loop", lambda *a, **k: "folded")
    out, report = fill_holes(mesh, keep_outer_border=False)
    assert report.n_filled == 4
    assert all(h.method == "min-area" and h.n_new_faces == h.n_edges - 2 for h in report.holes)
    assert is_watertight(out.faces) and euler_characteristic(out.faces) == 2
    assert out.to_trimesh().is_winding_consistent
    monkeypatch.setattr(holes_module, "_MIN_AREA_MAX_EDGES", 10)
    _, limited = fill_holes(mesh, keep_outer_border=False)
    assert limited.n_left == sum(h.n_edges > 10 for h in limited.holes) >= 2
    assert "too many for the minimum-area fallback" in limited.holes[0].reason


def test_bad_input_is_refused() -> None:
    with pytest.raises(ValidationError, match="empty face list"):
        fill_holes(Mesh(np.zeros((3, 3)), np.zeros((0, 3), np.int64)))
    fin = Mesh([*np.eye(3).tolist(), [1.0, 1, 1], [2, 2, 2]], [[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    with pytest.raises(DegenerateGeometryError, match="edge-manifold mesh: 1 edges"):
        fill_holes(fin)
    with pytest.raises(ValidationError, match="max_hole_edges"):
        fill_holes(grid_mesh(3, 3), max_hole_edges=2)
    with pytest.raises(ValidationError, match="max_hole_diameter"):
        fill_holes(grid_mesh(3, 3), max_hole_diameter=-1.0)
    with pytest.raises(MeshwrightError, match="non-finite"):
        Mesh(np.array([[np.nan, 0, 0], [1, 0, 0], [0, 1, 0]]), [[0, 1, 2]])


@pytest.mark.slow
def test_bunny_range_scans(data_dir: Path) -> None:
    from meshwright.io.range_grid import read_range_grid
    from meshwright.surface.grid_mesh import organised_grid_mesh

    results = {}
    for name in ("bun000", "bun090", "bun270"):
        grid = read_range_grid(data_dir / "scans" / "stanford_bunny" / f"{name}.ply")
        spacing = float(np.nanmedian(np.linalg.norm(np.diff(grid, axis=1), axis=2)))
        mesh = organised_grid_mesh(grid, max_edge=3 * spacing)
        out, report = fill_holes(mesh, max_hole_edges=50)
        results[name] = (report.n_found, report.n_filled, report.n_left)
        assert is_edge_manifold(out.faces)
        assert report.n_filled >= 0.95 * report.n_found
        left = [h for h in report.holes if not h.is_border and not h.filled]
        assert all("max_hole_edges" in h.reason for h in left)
        # every hole that fitted the limit is closed: a second pass finds only those left
        _, again = fill_holes(out, max_hole_edges=50)
        assert again.n_found == report.n_left and again.n_filled == 0
        patch = out.vertices[mesh.n_vertices :]
        lo, hi = mesh.bounds()
        assert np.all((patch >= lo - spacing) & (patch <= hi + spacing))
    # measured: bun000 239 found / 235 filled, bun090 215 / 211, bun270 183 / 182
    assert results["bun000"][0] > 100


@pytest.mark.slow
def test_bun_zipper_base_holes_are_closed(data_dir: Path) -> None:
    from meshwright.io import load

    mesh = load(data_dir / "scans" / "stanford_bunny" / "reconstruction" / "bun_zipper.ply")
    assert [loop.size for loop in boundary_loops(mesh.faces)] == [80, 42, 40, 39, 22]
    out, report = fill_holes(mesh)
    assert report.n_filled == 5 and report.n_borders == 0
    assert is_watertight(out.faces) and euler_characteristic(out.faces) == 2
    assert out.to_trimesh().is_winding_consistent
