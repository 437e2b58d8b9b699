"""Screened Poisson: accuracy on surfaces with known shape, bubble trimming, normals handling,
bad input, and the headline real check on the six merged Stanford bunny scans."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from meshwright.cloud.normals import (
    estimate_normals,
    orient_normals_consistent,
    orient_normals_towards,
)
from meshwright.core.errors import (
    DegenerateGeometryError,
    MeshwrightError,
    TooFewPointsError,
    ValidationError,
)
from meshwright.core.mesh import Mesh
from meshwright.core.pointcloud import PointCloud
from meshwright.core.transform import RigidTransform
from meshwright.evaluate.distances import distance_statistics, point_to_mesh_distances
from meshwright.io import load
from meshwright.surface.ball_pivoting import boundary_edge_count
from meshwright.surface.poisson import mean_spacing, poisson_mesh

BUNNY_SCANS = ["bun000.ply", "bun045.ply", "bun090.ply", "bun180.ply", "bun270.ply", "bun315.ply"]


def _sphere_points(n: int, seed: int = 0) -> np.ndarray:
    p = np.random.default_rng(seed).normal(size=(n, 3))
    return p / np.linalg.norm(p, axis=1, keepdims=True)


def _signed_volume(mesh: Mesh) -> float:
    tri = mesh.triangles()
    return float(np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6.0)


@pytest.fixture(scope="module")
def hemisphere() -> PointCloud:
    """Noisy upper half of the unit sphere (sigma 2 mm in metres), normals from the truth."""
    rng = np.random.default_rng(1)
    p = _sphere_points(6000, seed=1)
    p = p[p[:, 2] > 0]
    noisy = p + rng.normal(scale=0.002, size=p.shape)
    return PointCloud(noisy, normals=p, unit="m")


def test_closed_sphere_is_accurate_and_untouched_by_trimming() -> None:
    p = _sphere_points(4000) * 0.05  # radius 50 mm, in metres
    cloud = PointCloud(p, normals=p / 0.05, unit="m")
    mesh, info = poisson_mesh(cloud, depth=6)
    r = np.linalg.norm(mesh.vertices, axis=1)
    assert np.sqrt(np.mean((r - 0.05) ** 2)) < 0.1 * info.voxel_size
    assert np.abs(r - 0.05).max() < 0.5 * info.voxel_size
    # nothing invented on a closed, uniformly sampled surface: trimming keeps everything
    assert info.trim == "both"
    assert (info.n_faces, info.removed_by_density, info.removed_by_distance) == (
        info.n_faces_raw,
        0,
        0,
    )
    assert boundary_edge_count(mesh.faces) == 0
    assert _signed_volume(mesh) == pytest.approx(4 / 3 * np.pi * 0.05**3, rel=0.02)
    assert mesh.unit == "m"
    assert info.normals == "given"
    assert info.spacing == pytest.approx(mean_spacing(p))
    assert info.voxel_size == pytest.approx(1.1 * np.ptp(p, axis=0).max() / 64)


def test_density_is_kept_as_a_vertex_attribute() -> None:
    p = _sphere_points(3000)
    mesh, info = poisson_mesh(PointCloud(p, normals=p), depth=5, trim="none")
    density = mesh.vertex_attributes["density"]
    assert density.shape == (mesh.n_vertices,)
    assert np.all(np.isfinite(density))
    assert info.density_threshold is None and info.max_distance is None
    assert mesh.n_faces == info.n_faces_raw


def test_bubbles_are_trimmed_and_what_is_left_is_the_surface(hemisphere: PointCloud) -> None:
    raw, _ = poisson_mesh(hemisphere, depth=6, trim="none")
    assert raw.vertices[:, 2].min() < -0.3  # the invented lower half
    truth_rms = {}
    for trim in ("density", "distance", "both"):
        mesh, info = poisson_mesh(hemisphere, depth=6, trim=trim)  # type: ignore[arg-type]
        d_cloud, _ = cKDTree(hemisphere.points).query(mesh.vertices)
        r = np.linalg.norm(mesh.vertices, axis=1)
        truth_rms[trim] = float(np.sqrt(np.mean((r - 1.0) ** 2)))
        assert mesh.vertices[:, 2].min() > (-0.2 if trim == "density" else -0.1)
        assert mesh.n_faces < raw.n_faces
        if info.max_distance is not None:
            assert d_cloud.max() <= info.max_distance
            assert info.removed_by_distance > 0
        if info.density_threshold is not None:
            assert mesh.vertex_attributes["density"].min() >= info.density_threshold
    # noise sigma is 2 mm: the trimmed surfaces lie within a few sigma of the truth
    assert truth_rms["both"] < 0.004
    assert truth_rms["distance"] < 0.004
    assert truth_rms["density"] < 0.008


def test_density_quantile_removes_about_that_fraction() -> None:
    p = _sphere_points(3000)
    raw, _ = poisson_mesh(PointCloud(p, normals=p), depth=5, trim="none")
    _, info = poisson_mesh(PointCloud(p, normals=p), depth=5, trim="density", density_quantile=0.1)
    removed = info.removed_by_density / info.n_vertices_raw
    assert 0.08 <= removed <= 0.12
    assert info.density_threshold == pytest.approx(
        float(np.quantile(raw.vertex_attributes["density"], 0.1))
    )


def test_explicit_max_distance_is_used(hemisphere: PointCloud) -> None:
    mesh, info = poisson_mesh(hemisphere, depth=6, trim="distance", max_distance=0.01)
    assert info.max_distance == 0.01
    assert cKDTree(hemisphere.points).query(mesh.vertices)[0].max() <= 0.01


def test_normals_are_estimated_and_oriented_when_missing() -> None:
    p = _sphere_points(3000, seed=3)
    mesh, info = poisson_mesh(PointCloud(p), depth=5)
    assert info.normals == "estimated+propagated"
    assert _signed_volume(mesh) > 0.9 * 4 / 3 * np.pi  # outward: a solid, not an inverted one
    r = np.linalg.norm(mesh.vertices, axis=1)
    assert np.abs(r - 1).max() < 0.5 * info.voxel_size
    # towards a viewpoint: a cap seen from above
    cap = p[p[:, 2] > 0.5]
    cap_mesh, cap_info = poisson_mesh(PointCloud(cap), depth=6, viewpoint=[0.0, 0.0, 3.0])
    assert cap_info.normals == "estimated+viewpoint"
    cap_r = np.linalg.norm(cap_mesh.vertices, axis=1)
    assert np.sqrt(np.mean((cap_r - 1) ** 2)) < 0.02  # Poisson flares a little at the rim
    assert cap_mesh.vertices[:, 2].min() > 0.4


def test_colours_follow_and_input_is_unchanged() -> None:
    p = _sphere_points(3000, seed=4)
    colors = np.where(p[:, 2:] > 0, [[255, 0, 0]], [[0, 0, 255]]).astype(np.uint8)
    cloud = PointCloud(p, colors, p.copy())
    before = cloud.points.copy()
    mesh, _ = poisson_mesh(cloud, depth=5)
    assert mesh.vertex_colors is not None
    top = mesh.vertices[:, 2] > 0.3
    bottom = mesh.vertices[:, 2] < -0.3
    assert np.all(mesh.vertex_colors[top, 0] > 200) and np.all(mesh.vertex_colors[top, 2] < 55)
    assert np.all(mesh.vertex_colors[bottom, 2] > 200)
    np.testing.assert_array_equal(cloud.points, before)
    # a cloud without colours gives a mesh without colours
    assert poisson_mesh(cloud.replace(colors=None), depth=5)[0].vertex_colors is None


def test_too_few_points() -> None:
    p = _sphere_points(5)
    with pytest.raises(TooFewPointsError, match="at least 10 points, got 5"):
        poisson_mesh(PointCloud(p, normals=p))


def test_collinear_points_without_normals() -> None:
    t = np.linspace(0, 1, 50)
    with pytest.raises(DegenerateGeometryError, match="one line"):
        poisson_mesh(PointCloud(np.c_[t, 2 * t, 3 * t]))


def test_planar_points_cannot_get_normals_propagated_wrong() -> None:
    # coplanar points get normals (the plane's) and a viewpoint decides their side
    xy = np.random.default_rng(0).uniform(size=(400, 2))
    cloud = PointCloud(np.c_[xy, np.zeros(400)])
    mesh, info = poisson_mesh(cloud, depth=5, viewpoint=[0.5, 0.5, 1.0])
    assert info.normals == "estimated+viewpoint"
    assert np.abs(mesh.vertices[:, 2]).max() < 0.05


def test_nan_points_are_rejected() -> None:
    p = _sphere_points(100)
    p[3, 1] = np.nan
    with pytest.raises(ValidationError, match="non-finite"):
        poisson_mesh(PointCloud(p))


def test_zero_normals_are_rejected() -> None:
    p = _sphere_points(100)
    n = p.copy()
    n[:7] = 0.0
    with pytest.raises(ValidationError, match="7 of the cloud's normals have zero length"):
        poisson_mesh(PointCloud(p, normals=n))


def test_identical_points_cannot_get_normals() -> None:
    with pytest.raises(DegenerateGeometryError):
        poisson_mesh(PointCloud(np.ones((20, 3))))


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"trim": "bubbles"}, "`trim` must be one of"),
        ({"depth": 0}, "`depth` must be an integer in 1..16"),
        ({"depth": 9.5}, "`depth` must be an integer"),
        ({"scale": -1.0}, "`scale` must be a finite number > 0"),
        ({"density_quantile": 1.0}, r"`density_quantile` must be in \[0, 1\)"),
        ({"max_distance": 0.0}, "`max_distance` must be a finite number > 0"),
        ({"viewpoint": [0.0, 1.0]}, "`viewpoint` must have shape"),
    ],
)
def test_bad_options(options: dict[str, object], message: str) -> None:
    p = _sphere_points(100)
    cloud = PointCloud(p) if "viewpoint" in options else PointCloud(p, normals=p)
    with pytest.raises(ValidationError, match=message):
        poisson_mesh(cloud, **options)  # type: ignore[arg-type]


def test_not_a_cloud() -> None:
    with pytest.raises(MeshwrightError, match="must be a PointCloud"):
        poisson_mesh(np.zeros((20, 3)))  # type: ignore[arg-type]


def _merged_bunny(folder: Path) -> PointCloud:
    """The six scans in world coordinates (p_world = R(q)^T p + t), normals towards each scanner.

    The Cyberware scanner looks at the object along the scan frame's -z from the +z side: the
    test below checks that orienting towards +z agrees with an outward orientation.
    """
    poses = {}
    for line in (folder / "bun.conf").read_text().splitlines():
        f = line.split()
        if f and f[0] == "bmesh":
            R = Rotation.from_quat(np.array(f[5:9], float)).as_matrix()
            poses[f[1]] = RigidTransform(R.T, np.array(f[2:5], float))
    clouds = []
    for name in BUNNY_SCANS:
        scan = estimate_normals(load(folder / name), k=20)
        scan = orient_normals_towards(scan, [0.0, 0.0, 10.0])  # scanner on the +z side
        clouds.append(scan.transformed(poses[name]).replace(attributes={}, unit="m"))
    return PointCloud.concatenate(clouds)


@pytest.mark.slow
def test_bunny_scans_poisson_against_zipper(data_dir: Path) -> None:
    folder = data_dir / "scans" / "stanford_bunny"
    cloud = _merged_bunny(folder)
    assert cloud.normals is not None
    # the scanner side: normals turned towards +z in each scan agree with an orientation
    # propagated over the merged cloud (outward on a closed surface)
    propagated = orient_normals_consistent(cloud.replace(normals=cloud.normals), k=10)
    assert propagated.normals is not None
    agree = np.einsum("ij,ij->i", propagated.normals, cloud.normals) > 0
    assert agree.mean() > 0.99
    zipper = load(folder / "reconstruction" / "bun_zipper.ply")
    t0 = time.perf_counter()
    mesh, info = poisson_mesh(cloud, depth=8)
    seconds = time.perf_counter() - t0
    to_zipper = distance_statistics(point_to_mesh_distances(mesh.vertices, zipper))
    back = point_to_mesh_distances(zipper.vertices, mesh)
    # the zipper was built from more scans than these six: 11 % of its vertices (top of the head,
    # under the chin) are > 1 mm from every scan point, so only the scanned part is compared back
    scanned = cKDTree(cloud.points).query(zipper.vertices)[0] < 1e-3
    back_scanned = distance_statistics(back[scanned])
    print(
        f"\nbunny poisson depth 8: {len(cloud)} points, {mesh.n_faces} faces, {seconds:.1f} s; "
        f"mesh->zipper RMS {to_zipper['rms'] * 1e3:.3f} mm max {to_zipper['max'] * 1e3:.2f} mm; "
        f"zipper(scanned {scanned.mean():.1%})->mesh RMS {back_scanned['rms'] * 1e3:.3f} mm "
        f"max {back_scanned['max'] * 1e3:.2f} mm; all zipper->mesh RMS "
        f"{distance_statistics(back)['rms'] * 1e3:.2f} mm"
    )
    assert to_zipper["rms"] <= 0.0005  # the goal: 0.5 mm
    assert to_zipper["max"] < 0.005  # no bubble left
    assert back_scanned["rms"] <= 0.0005
    assert 0.85 < scanned.mean() < 0.95
    assert info.removed_by_density + info.removed_by_distance > 0
    assert 250_000 < mesh.n_faces < info.n_faces_raw
