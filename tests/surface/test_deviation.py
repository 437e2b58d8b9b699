"""Deviation between a mesh and a reference cloud or mesh, both directions."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import trimesh

from meshwright.core.errors import TooFewPointsError, ValidationError
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.io import load
from meshwright.surface.deviation import mesh_deviation, sample_surface_points


def _plane(n: int = 21, size: float = 2.0) -> Mesh:
    x, y = np.meshgrid(np.linspace(0, size, n), np.linspace(0, size, n), indexing="xy")
    vertices = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1)
    idx = np.arange(n * n).reshape(n, n)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, d = idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    faces = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)])
    return Mesh(vertices, faces, unit="m")


def _sphere(radius: float) -> Mesh:
    ico = trimesh.creation.icosphere(subdivisions=4, radius=radius)
    return Mesh(np.asarray(ico.vertices, float), np.asarray(ico.faces), unit="m")


def test_mesh_against_itself_is_zero() -> None:
    sphere = _sphere(1.0)
    dev = mesh_deviation(sphere, sphere)
    assert dev.rms == pytest.approx(0.0, abs=1e-6) and dev.hausdorff == pytest.approx(0, abs=1e-6)
    assert dev.reference_kind == "mesh" and dev.primary == "forward"
    cloud_dev = mesh_deviation(sphere, sphere.to_pointcloud())
    assert cloud_dev.reference_kind == "cloud" and cloud_dev.primary == "backward"
    assert cloud_dev.rms == pytest.approx(0.0, abs=1e-6)
    assert cloud_dev.forward["max"] == 0.0  # every vertex is a reference point


@pytest.mark.parametrize("shift", [1e-4, 0.01, 0.3])
def test_shifted_copy_deviates_by_the_shift(shift: float) -> None:
    plane = _plane()
    moved = plane.replace(vertices=plane.vertices + np.array([0.0, 0.0, shift]))
    for reference in (moved, moved.to_pointcloud()):
        dev = mesh_deviation(plane, reference, bins=10)
        for stats in (dev.forward, dev.backward):
            assert stats["rms"] == pytest.approx(shift, rel=1e-5)
            assert stats["max"] == pytest.approx(shift, rel=1e-5)
            assert stats["count"] == plane.n_vertices
        assert dev.rms == pytest.approx(shift, rel=1e-5)
        assert dev.mean == pytest.approx(shift, rel=1e-5)
        assert dev.hausdorff == pytest.approx(shift, rel=1e-5) and dev.max == dev.hausdorff
        assert sum(dev.histogram_counts) == plane.n_vertices
        assert len(dev.histogram_edges) == 11 and dev.histogram_edges[0] == 0.0


def test_concentric_spheres_and_the_two_directions() -> None:
    inner, outer = _sphere(1.0), _sphere(1.1)
    dev = mesh_deviation(inner, outer)
    # vertices lie on the spheres; faceting puts triangle interiors up to ~1e-3 inside
    assert dev.forward["median"] == pytest.approx(0.1, abs=2e-3)
    assert dev.backward["median"] == pytest.approx(0.1, abs=2e-3)
    # a partial reference: the backward direction only sees what the reference covers
    cap = outer.to_pointcloud().select(outer.vertices[:, 2] > 0.5)
    part = mesh_deviation(inner, cap)
    assert part.rms == pytest.approx(0.1, abs=2e-3)  # cap points -> inner sphere
    assert part.forward["max"] > 1.0  # the far side of the inner sphere is far from the cap


def test_surface_samples_catch_what_vertices_miss() -> None:
    # a flat square of two triangles against a reference with a bump in the middle
    square = Mesh(
        np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]), np.array([[0, 1, 2], [0, 2, 3]])
    )
    bump = _plane(11, 1.0)
    v = np.array(bump.vertices)
    v[:, 2] = 0.2 * np.exp(-((v[:, 0] - 0.5) ** 2 + (v[:, 1] - 0.5) ** 2) / 0.02)
    bumpy = bump.replace(vertices=v, unit=None)
    vertices_only = mesh_deviation(square, bumpy)
    sampled = mesh_deviation(square, bumpy, surface_samples=2_000, seed=1)
    assert vertices_only.forward["max"] < 1e-3  # corners sit on the flat part
    assert sampled.forward["max"] > 0.1  # samples near the centre see the bump
    assert sampled.forward["count"] == 4 + 2_000


def test_sample_surface_points_lie_on_the_triangles() -> None:
    plane = _plane(5, 2.0)
    pts = sample_surface_points(plane, 500, seed=3)
    assert pts.shape == (500, 3)
    assert np.all(pts[:, 2] == 0) and pts[:, :2].min() >= 0 and pts[:, :2].max() <= 2
    # uniform by area: the four quadrants get about a quarter each
    quadrant = (pts[:, 0] > 1).astype(int) * 2 + (pts[:, 1] > 1)
    counts = np.bincount(quadrant, minlength=4)
    assert counts.min() > 90


def test_deviation_metrics_are_plain_numbers_with_unit() -> None:
    plane = _plane()
    dev = mesh_deviation(plane, plane.replace(vertices=plane.vertices + np.array([0, 0, 0.05])))
    metrics = dev.to_metrics()
    assert metrics["unit"] == "m" and metrics["rms"] == pytest.approx(0.05, rel=1e-5)
    assert metrics["max"] == metrics["hausdorff"]
    assert sum(metrics["histogram"]["counts"]) == plane.n_vertices
    assert math.isfinite(metrics["forward"]["p95"])


def test_bad_input() -> None:
    plane = _plane(3)
    with pytest.raises(ValidationError, match="no faces"):
        mesh_deviation(plane.replace(faces=np.zeros((0, 3), np.int64)), plane)
    with pytest.raises(ValidationError, match="reference mesh has no faces"):
        mesh_deviation(plane, plane.replace(faces=np.zeros((0, 3), np.int64)))
    with pytest.raises(TooFewPointsError, match="empty"):
        mesh_deviation(plane, PointCloud(np.zeros((0, 3))))
    with pytest.raises(ValidationError, match="unit 'm'"):
        mesh_deviation(plane, plane.to_pointcloud().replace(unit="mm"))
    with pytest.raises(ValidationError, match="bins"):
        mesh_deviation(plane, plane, bins=0)
    with pytest.raises(ValidationError, match="Mesh or a PointCloud"):
        mesh_deviation(plane, np.zeros((3, 3)))  # type: ignore[arg-type]


@pytest.mark.slow
def test_real_scan_and_lower_resolution_against_bun_zipper(data_dir: Path) -> None:
    """bun000 is in the reconstruction's frame (identity pose in bun.conf), metres."""
    folder = data_dir / "scans/stanford_bunny"
    zipper = load(folder / "reconstruction/bun_zipper.ply")
    scan = load(folder / "bun000.ply")
    dev = mesh_deviation(zipper, scan)
    assert dev.primary == "backward" and dev.backward["count"] == len(scan)
    # scan points -> reconstruction surface: measured 0.13 mm RMS, 0.065 mm median
    assert dev.rms < 2e-4 and dev.backward["median"] < 1e-4
    # one view sees one side: the far side of the reconstruction is centimetres from the scan
    assert dev.forward["max"] > 0.03 and dev.hausdorff == dev.forward["max"]
    res2 = load(folder / "reconstruction/bun_zipper_res2.ply")
    coarse = mesh_deviation(res2, zipper)
    # measured: forward RMS 0.041 mm, backward RMS 0.15 mm, Hausdorff 1.3 mm
    assert coarse.rms < 1e-4 and coarse.backward["rms"] < 2.5e-4
    assert coarse.hausdorff < 2e-3
