"""Deviation between a mesh and a reference cloud or mesh, both directions."""

from __future__ import annotations

import json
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
    assert dev.to_reference.rms == pytest.approx(0.0, abs=1e-6)
    assert dev.hausdorff == pytest.approx(0, abs=1e-6) and dev.reference_kind == "mesh"
    cloud_dev = mesh_deviation(sphere, sphere.to_pointcloud())
    assert cloud_dev.reference_kind == "cloud"
    assert cloud_dev.from_reference.rms == pytest.approx(0.0, abs=1e-6)
    assert cloud_dev.to_reference.max == 0.0  # every vertex is a reference point


@pytest.mark.parametrize("shift", [1e-4, 0.01, 0.3])
def test_shifted_copy_deviates_by_the_shift(shift: float) -> None:
    plane = _plane()
    moved = plane.replace(vertices=plane.vertices + np.array([0.0, 0.0, shift]))
    for reference in (moved, moved.to_pointcloud()):
        dev = mesh_deviation(plane, reference, bins=10)
        for stats in (dev.to_reference, dev.from_reference):
            assert stats.rms == pytest.approx(shift, rel=1e-5)
            assert stats.mean == pytest.approx(shift, rel=1e-5)
            assert stats.max == pytest.approx(shift, rel=1e-5)
            assert stats.count == plane.n_vertices
            assert sum(stats.histogram_counts) == plane.n_vertices
            assert len(stats.histogram_edges) == 11 and stats.histogram_edges[0] == 0.0
        assert dev.hausdorff == pytest.approx(shift, rel=1e-5)


def test_plane_against_a_smaller_offset_patch_the_directions_differ() -> None:
    """A 2 x 2 plane at z = 0 against a 1 x 1 patch at z = 0.1 over its middle: every patch
    point is 0.1 above the plane (from_reference), while the plane's vertices outside the
    patch's footprint are sqrt(d_xy^2 + 0.1^2) from it (to_reference)."""
    plane = _plane(21, 2.0)  # vertices every 0.1 over [0, 2]^2
    patch = _plane(11, 1.0)
    patch = patch.replace(vertices=patch.vertices + np.array([0.5, 0.5, 0.1]))
    dev = mesh_deviation(plane, patch, bins=8)
    v = plane.vertices
    gap = np.clip(np.maximum(0.5 - v[:, :2], v[:, :2] - 1.5), 0.0, None)
    expected = np.sqrt((gap**2).sum(axis=1) + 0.1**2)
    to_ref, from_ref = dev.to_reference, dev.from_reference
    assert to_ref.count == 441 and from_ref.count == 121
    assert to_ref.max == pytest.approx(np.sqrt(0.5 + 0.01), rel=1e-5)  # the plane's corner
    assert to_ref.rms == pytest.approx(np.sqrt(np.mean(expected**2)), rel=1e-5)
    assert to_ref.mean == pytest.approx(expected.mean(), rel=1e-5)
    for key in ("rms", "mean", "max", "median"):
        assert getattr(from_ref, key) == pytest.approx(0.1, rel=1e-5)
    assert dev.hausdorff == to_ref.max
    # the histograms span each direction's own range
    assert to_ref.histogram_edges[-1] == pytest.approx(to_ref.max)
    assert from_ref.histogram_edges[-1] == pytest.approx(0.1, rel=1e-5)
    # swapping the roles swaps the directions
    swapped = mesh_deviation(patch, plane, bins=8)
    assert swapped.to_reference.rms == pytest.approx(from_ref.rms, rel=1e-5)
    assert swapped.from_reference.max == pytest.approx(to_ref.max, rel=1e-5)
    flat = dev.flat_metrics()
    assert flat["deviation_to_reference_max"] == pytest.approx(to_ref.max)
    assert flat["deviation_from_reference_rms"] == pytest.approx(0.1, rel=1e-5)
    assert flat["deviation_hausdorff"] == dev.hausdorff
    text = dev.summary("m")
    assert text.startswith("mesh -> reference: RMS ") and "reference -> mesh: RMS 0.1 m" in text


def test_concentric_spheres_and_the_two_directions() -> None:
    inner, outer = _sphere(1.0), _sphere(1.1)
    dev = mesh_deviation(inner, outer)
    # vertices lie on the spheres; faceting puts triangle interiors up to ~1e-3 inside
    assert dev.to_reference.median == pytest.approx(0.1, abs=2e-3)
    assert dev.from_reference.median == pytest.approx(0.1, abs=2e-3)
    # a partial reference: from_reference only sees what the reference covers
    cap = outer.to_pointcloud().select(outer.vertices[:, 2] > 0.5)
    part = mesh_deviation(inner, cap)
    assert part.from_reference.rms == pytest.approx(0.1, abs=2e-3)  # cap points -> inner sphere
    assert part.to_reference.max > 1.0  # the far side of the inner sphere is far from the cap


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
    assert vertices_only.to_reference.max < 1e-3  # corners sit on the flat part
    assert sampled.to_reference.max > 0.1  # samples near the centre see the bump
    assert sampled.to_reference.count == 4 + 2_000
    assert sampled.from_reference.count == bump.n_vertices + 2_000
    assert "2,000 surface samples" in sampled.to_reference.measured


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
    metrics = json.loads(json.dumps(dev.to_metrics()))
    assert metrics["unit"] == "m" and set(metrics) == {
        "reference_kind",
        "unit",
        "to_reference",
        "from_reference",
        "hausdorff",
    }
    for name in ("to_reference", "from_reference"):
        assert metrics[name]["rms"] == pytest.approx(0.05, rel=1e-5)
        assert sum(metrics[name]["histogram"]["counts"]) == plane.n_vertices
        assert math.isfinite(metrics[name]["p95"]) and metrics[name]["measured"]
    assert metrics["hausdorff"] == pytest.approx(0.05, rel=1e-5)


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
    assert dev.from_reference.count == len(scan)
    # scan points -> reconstruction surface: measured 0.13 mm RMS, 0.065 mm median
    assert dev.from_reference.rms < 2e-4 and dev.from_reference.median < 1e-4
    # one view sees one side: the far side of the reconstruction is centimetres from the scan
    assert dev.to_reference.max > 0.03 and dev.hausdorff == dev.to_reference.max
    res2 = load(folder / "reconstruction/bun_zipper_res2.ply")
    coarse = mesh_deviation(res2, zipper)
    # measured: to_reference RMS 0.041 mm, from_reference RMS 0.15 mm, Hausdorff 1.3 mm
    assert coarse.to_reference.rms < 1e-4 and coarse.from_reference.rms < 2.5e-4
    assert coarse.hausdorff < 2e-3
