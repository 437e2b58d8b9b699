"""Breaklines: a roof with sharp ridges meshed with and without them, against the true surface."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from meshwright.core.errors import DegenerateGeometryError, TooFewPointsError, ValidationError
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.surface.breaklines import constrained_delaunay_25d, polylines_from_cloud
from meshwright.surface.delaunay import delaunay_25d


def _roof(xy: np.ndarray) -> np.ndarray:
    """A ridge along x at y = 0 and a crease across it at x = 0.3: piecewise planar."""
    return 0.5 - 0.6 * np.abs(xy[:, 1]) - 0.3 * np.maximum(xy[:, 0] - 0.3, 0.0)


def _cloud(n: int = 4000, seed: int = 0) -> np.ndarray:
    xy = np.random.default_rng(seed).random((n, 2)) * 2.0 - 1.0
    return np.column_stack([xy, _roof(xy)])


def _lines() -> list[np.ndarray]:
    t = np.linspace(-1.0, 1.0, 21)
    ridge = np.column_stack([t, np.zeros_like(t)])
    crease = np.column_stack([np.full_like(t, 0.3), t])
    return [np.column_stack([p, _roof(p)]) for p in (ridge, crease)]


def _deviation_near_ridge(mesh: Mesh, band: float = 0.05) -> float:
    """Max |mesh - true surface| (float64) over the barycentric samples (centroid, edge
    midpoints, inner points) within ``band`` of the ridge y = 0, away from the hull's rim."""
    tri = mesh.triangles()
    w = np.array(
        [[1, 1, 1], [1, 1, 0], [0, 1, 1], [1, 0, 1], [2, 1, 1], [1, 2, 1], [1, 1, 2]], float
    )
    w /= w.sum(axis=1, keepdims=True)
    samples = np.einsum("sk,mkd->msd", w, tri).reshape(-1, 3)
    near = (np.abs(samples[:, 1]) < band) & (np.abs(samples[:, 0]) < 0.9)  # not the hull rim
    return float(np.abs(samples[near, 2] - _roof(samples[near, :2])).max())


def test_breaklines_keep_the_ridge_sharp() -> None:
    pts = _cloud()
    plain = delaunay_25d(pts, plane="xy")
    forced = constrained_delaunay_25d(pts, _lines(), plane="xy")
    dev_plain = _deviation_near_ridge(plain)
    dev_forced = _deviation_near_ridge(forced)
    # measured: plain ~2e-2 (triangles straddle the ridge), breaklines ~1e-16 (planar pieces)
    assert dev_plain > 5e-3
    assert dev_forced < 1e-12
    assert forced.meta["n_breakline_vertices"] == 41  # the shared crossing vertex merged
    assert forced.meta["n_segments"] == 40
    # every segment is an edge of the mesh
    edges = {
        tuple(sorted(e))
        for f in forced.faces.tolist()
        for e in ((f[0], f[1]), (f[1], f[2]), (f[2], f[0]))
    }
    bl = np.flatnonzero(forced.vertex_attributes["breakline_vertex"])
    assert len(bl) == 41
    by_xy = {tuple(np.round(forced.vertices[i, :2], 9)): int(i) for i in bl}
    ridge = _lines()[0]
    for a, b in itertools.pairwise(ridge):
        ia, ib = by_xy[tuple(np.round(a[:2], 9))], by_xy[tuple(np.round(b[:2], 9))]
        assert tuple(sorted((ia, ib))) in edges
    assert (forced.face_normals()[:, 2] > 0).all()


def test_clearance_and_attributes_follow() -> None:
    pts = _cloud(2000, seed=1)
    colors = np.random.default_rng(2).integers(0, 256, (2000, 3)).astype(np.uint8)
    cloud = PointCloud(pts, colors=colors, attributes={"w": np.arange(2000.0)}, unit="mm")
    mesh = constrained_delaunay_25d(cloud, _lines(), plane="xy", clearance=0.01)
    pid = mesh.vertex_attributes["point_index"]
    is_bl = mesh.vertex_attributes["breakline_vertex"]
    assert mesh.unit == "mm"
    assert (pid[is_bl] == -1).all()
    assert mesh.vertex_colors is not None
    np.testing.assert_array_equal(mesh.vertex_colors[~is_bl], colors[pid[~is_bl]])
    np.testing.assert_array_equal(mesh.vertex_attributes["w"][~is_bl], pid[~is_bl])
    removed = mesh.meta["removed_near_breakline"]
    near = (np.abs(pts[:, 1]) <= 0.01) | (np.abs(pts[:, 0] - 0.3) <= 0.01)
    assert removed == int(near.sum())
    assert not np.isin(np.flatnonzero(near), pid).any()


def test_polylines_from_edge_cloud() -> None:
    lines = _lines()
    cloud = PointCloud(np.concatenate(lines), attributes={"track_id": np.repeat([7, 3], 21)})
    back = polylines_from_cloud(cloud)
    assert len(back) == 2
    np.testing.assert_array_equal(back[0], lines[0])
    np.testing.assert_array_equal(back[1], lines[1])
    with pytest.raises(ValidationError, match="track_id"):
        polylines_from_cloud(PointCloud(np.zeros((3, 3))))


def test_breakline_errors() -> None:
    pts = _cloud(500)
    crossing = [
        np.array([[-0.5, -0.5, 0.0], [0.5, 0.5, 0.0]]),
        np.array([[-0.5, 0.5, 0.0], [0.5, -0.5, 0.0]]),
    ]
    with pytest.raises(DegenerateGeometryError, match="cross"):
        constrained_delaunay_25d(pts, crossing, plane="xy")
    step = [
        np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0]]),
        np.array([[0.5, 0.0, 1.0], [0.9, 0.0, 0.0]]),
    ]
    with pytest.raises(DegenerateGeometryError, match="different heights"):
        constrained_delaunay_25d(pts, step, plane="xy")
    with pytest.raises(ValidationError, match="at least 2 vertices"):
        constrained_delaunay_25d(pts, [np.zeros((1, 3))], plane="xy")
    with pytest.raises(ValidationError, match="non-finite"):
        constrained_delaunay_25d(pts, [np.array([[0, 0, np.nan], [1, 1, 1.0]])], plane="xy")
    with pytest.raises(ValidationError, match="list"):
        constrained_delaunay_25d(pts, np.zeros((3, 3)), plane="xy")  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="non-zero length"):
        constrained_delaunay_25d(pts, [np.zeros((2, 3))], plane="xy")
    with pytest.raises(ValidationError, match="clearance"):
        constrained_delaunay_25d(pts, _lines(), clearance=-1.0)
    with pytest.raises(TooFewPointsError):
        constrained_delaunay_25d(pts[:2], _lines())
    with pytest.raises(TooFewPointsError, match="clearance"):
        constrained_delaunay_25d(pts, _lines(), plane="xy", clearance=5.0)
