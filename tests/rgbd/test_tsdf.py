"""TSDF volume: fusion of exact synthetic depth against the true surface, raycast against the
true depth, closed welded meshes, bad input, and (slow) real Kinect frames against Open3D."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from meshwright.core.errors import ValidationError
from meshwright.evaluate.distances import point_to_mesh_distances
from meshwright.rgbd.tsdf import RaycastMaps, TSDFVolume
from meshwright.synth.rgbd import KinectNoise, kinect_camera, rgbd_sequence
from meshwright.synth.scene import default_scene, sphere_scene
from meshwright.synth.viewpoints import orbit_cameras

VOXEL = 0.004


@pytest.fixture(scope="module")
def scene_seq():  # type: ignore[no-untyped-def]
    scene = default_scene()
    cams = orbit_cameras(
        kinect_camera(320, 240), scene.center(), n=6, distance=1.0, elevation_deg=45.0,
        start_deg=-40.0, sweep_deg=80.0,
    )  # fmt: skip
    seq = rgbd_sequence(scene, cams, noise=KinectNoise(quantization="none", sigma_coeff=0.0))
    return scene, seq


@pytest.fixture(scope="module")
def fused(scene_seq):  # type: ignore[no-untyped-def]
    _, seq = scene_seq
    vol = TSDFVolume(VOXEL)
    for i, frame in enumerate(seq.frames):
        n = vol.integrate(
            seq.depth_clean[i].astype(np.float32), frame.camera.K,
            seq.trajectory.poses[i].as_matrix(), frame.color,
        )  # fmt: skip
        assert n > 0
    return vol


def _pose(seq, i: int) -> np.ndarray:  # type: ignore[no-untyped-def]
    return np.asarray(seq.frames[i].camera.pose.inverse().as_matrix())


def test_mesh_within_a_fraction_of_a_voxel_of_the_true_surface(scene_seq, fused) -> None:  # type: ignore[no-untyped-def]
    scene, _ = scene_seq
    mesh = fused.extract_mesh()
    assert mesh.n_faces > 10_000 and mesh.unit == "m"
    d = point_to_mesh_distances(mesh.vertices, scene.mesh(0.002))
    assert np.median(d) < 0.1 * VOXEL
    assert np.percentile(d, 95) < 0.5 * VOXEL
    # faces counter-clockwise seen from the free side: they agree with the tsdf gradient
    assert mesh.vertex_normals is not None
    vn = mesh.vertex_normals[mesh.faces].mean(axis=1)
    assert np.mean(np.einsum("ij,ij->i", mesh.face_normals(), vn) > 0) > 0.99
    # the ground (z = 0) is seen from above: its normals point up (within the noise of
    # nearest-pixel sdf samples: here a pixel is about one voxel wide on the ground)
    ground = np.abs(mesh.vertices[:, 2]) < 1e-3
    assert np.median(mesh.vertex_normals[ground, 2]) > 0.98


def test_mesh_colours_close_to_the_images(scene_seq, fused) -> None:  # type: ignore[no-untyped-def]
    _, seq = scene_seq
    mesh = fused.extract_mesh()
    assert mesh.vertex_colors is not None
    cam = seq.frames[3].camera
    uv, z = cam.project(mesh.vertices, return_depth=True)
    px = np.round(uv).astype(int)
    inside = (px[:, 0] >= 0) & (px[:, 0] < 320) & (px[:, 1] >= 0) & (px[:, 1] < 240)
    px, z, cols = px[inside], z[inside], mesh.vertex_colors[inside]
    seen = np.abs(seq.depth_clean[3][px[:, 1], px[:, 0]] - z) < VOXEL
    image = seq.frames[3].color
    assert image is not None
    diff = np.abs(cols[seen].astype(int) - image[px[seen, 1], px[seen, 0]].astype(int))
    assert seen.sum() > 5000
    assert np.median(diff) < 8


def test_raycast_depth_equals_the_true_depth(scene_seq, fused) -> None:  # type: ignore[no-untyped-def]
    _, seq = scene_seq
    i = 2
    K = seq.frames[i].camera.K
    maps = fused.raycast(K, _pose(seq, i), 320, 240)
    assert isinstance(maps, RaycastMaps) and maps.shape == (240, 320)
    truth = seq.depth_clean[i]
    both = maps.valid & (truth > 0)
    assert both.sum() > 0.95 * (truth > 0).sum()
    err = np.abs(maps.depth[both] - truth[both])
    assert np.median(err) < 0.1 * VOXEL
    assert np.mean(err < 0.5 * VOXEL) > 0.98
    # vertex = depth * K^-1 (u, v, 1); normals unit, towards the camera; colour present
    v, u = np.nonzero(both)
    ray = np.column_stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones(len(u))])
    np.testing.assert_allclose(maps.vertex[v, u], ray * maps.depth[v, u][:, None], atol=1e-5)
    n = maps.normal[v, u]
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-4)
    assert np.mean(np.einsum("ij,ij->i", n, ray) < 0) > 0.99
    assert np.isnan(maps.vertex[~maps.valid]).all() and (maps.depth[~maps.valid] == 0).all()
    assert maps.color is not None and maps.color[both].mean() > 20


def test_raycast_at_half_size_matches_full_size(scene_seq, fused) -> None:  # type: ignore[no-untyped-def]
    _, seq = scene_seq
    K = np.array(seq.frames[1].camera.K, dtype=float)
    full = fused.raycast(K, _pose(seq, 1), 320, 240)
    Kh = K.copy()
    Kh[:2] *= 0.5
    Kh[:2, 2] = (K[:2, 2] + 0.5) * 0.5 - 0.5  # pixel centres of the half-size image
    half = fused.raycast(Kh, _pose(seq, 1), 160, 120)
    both = half.valid & full.valid[::2, ::2]
    # half-size pixel (u, v) sees the full-size point (2u + 0.5, 2v + 0.5): compare loosely
    assert both.sum() > 0.9 * half.valid.sum() > 1000
    assert np.median(np.abs(half.depth[both] - full.depth[::2, ::2][both])) < 0.01


def test_sphere_seen_all_round_gives_a_closed_mesh() -> None:
    r = 0.12
    scene = sphere_scene(r)
    cams = orbit_cameras(
        kinect_camera(320, 240), (0.0, 0.0, 0.0), n=6, distance=0.8, elevation_deg=45.0
    ) + orbit_cameras(
        kinect_camera(320, 240), (0.0, 0.0, 0.0), n=6, distance=0.8, elevation_deg=-45.0,
        start_deg=30.0,
    )  # fmt: skip
    seq = rgbd_sequence(scene, cams, noise=KinectNoise(quantization="none", sigma_coeff=0.0))
    vol = TSDFVolume(0.006, color=False)
    for i, f in enumerate(seq.frames):
        vol.integrate(seq.depth_clean[i], f.camera.K, _pose(seq, i))
    mesh = vol.extract_mesh()
    assert mesh.vertex_colors is None
    radial = np.linalg.norm(mesh.vertices, axis=1)
    assert np.median(np.abs(radial - r)) < 0.15 * 0.006
    # welded and closed: every edge belongs to exactly two triangles, no duplicate vertices
    e = np.sort(mesh.faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    assert (counts == 2).all()
    assert len(np.unique(np.round(mesh.vertices, 9), axis=0)) == mesh.n_vertices
    cloud = vol.extract_cloud()
    assert len(cloud) == mesh.n_vertices and cloud.normals is not None
    # normals point outwards (within the projective-sdf noise at the silhouettes)
    dots = np.einsum("ij,ij->i", cloud.normals, cloud.points / radial[:, None])
    assert np.median(dots) > 0.97 and np.mean(dots > 0.8) > 0.95


def test_unseen_cells_give_no_triangles_and_depth_limits() -> None:
    K = np.array([[100.0, 0, 31.5], [0, 100.0, 23.5], [0, 0, 1]])
    vol = TSDFVolume(0.01, max_depth=2.0)
    far = np.full((48, 64), 2.5, dtype=np.float32)  # beyond max_depth: nothing fused
    assert vol.integrate(far, K, np.eye(4)) == 0 and vol.n_blocks == 0
    assert vol.extract_mesh().n_faces == 0 and len(vol.extract_cloud()) == 0
    maps = vol.raycast(K, np.eye(4), 64, 48)
    assert not maps.valid.any()
    depth = np.full((48, 64), 1.0, dtype=np.float32)
    depth[:, 32:] = 0.0  # right half: no measurement
    assert vol.integrate(depth, K, np.eye(4)) > 0
    mesh = vol.extract_mesh()
    # the plane z = 1 m, only where the left half of the image sees it (x < 0)
    np.testing.assert_allclose(mesh.vertices[:, 2], 1.0, atol=1e-3)
    assert mesh.vertices[:, 0].max() < 0.02 and mesh.vertices[:, 0].min() < -0.25
    assert vol.memory_bytes > 0 and "TSDFVolume" in repr(vol)


def test_bad_input_is_refused_with_a_clear_message() -> None:
    vol = TSDFVolume(0.01)
    K = np.array([[100.0, 0, 31.5], [0, 100.0, 23.5], [0, 0, 1]])
    depth = np.ones((48, 64), dtype=np.float32)
    with pytest.raises(
        ValidationError, match=r"`K` must be a 3x3 intrinsic matrix, got shape \(3, 4\)"
    ):
        vol.integrate(depth, np.zeros((3, 4)), np.eye(4))
    bad = np.eye(4)
    bad[0, 3] = np.nan
    with pytest.raises(ValidationError, match="`cam_to_world` contains non-finite values"):
        vol.integrate(depth, K, bad)
    with pytest.raises(ValidationError, match="must be a 4x4 camera-to-world matrix"):
        vol.raycast(K, np.eye(3), 64, 48)
    with pytest.raises(ValidationError, match="must hold a rotation"):
        vol.integrate(depth, K, np.diag([2.0, 1.0, 1.0, 1.0]))
    with pytest.raises(ValidationError, match=r"`depth` must be float metres .* got uint16"):
        vol.integrate(np.ones((48, 64), dtype=np.uint16), K, np.eye(4))
    with pytest.raises(ValidationError, match=r"`depth` must be an \(h, w\) image"):
        vol.integrate(np.ones((48, 64, 1), dtype=np.float32), K, np.eye(4))
    with pytest.raises(ValidationError, match="`color` must be"):
        vol.integrate(depth, K, np.eye(4), np.zeros((48, 63, 3), dtype=np.uint8))
    with pytest.raises(ValidationError, match="`depth` must be >= 0"):
        vol.integrate(-depth, K, np.eye(4))
    with pytest.raises(ValidationError, match="`block` must be one of"):
        TSDFVolume(0.01, block=6)
    with pytest.raises(ValidationError, match="`voxel` must be a finite number > 0"):
        TSDFVolume(0.0)
    with pytest.raises(ValidationError, match="`width` must be an integer"):
        vol.raycast(K, np.eye(4), 0, 48)


def _seven_scenes(data_dir: Path, n: int):  # type: ignore[no-untyped-def]
    import cv2

    seq = data_dir / "rgbd" / "7scenes_redkitchen_400_599"
    assert seq.is_dir(), "7-Scenes frames not found"  # part of ../shared/data
    frames = []
    for path in sorted(seq.glob("frame-*.depth.png"))[:n]:
        stem = path.name[: -len(".depth.png")]
        depth = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        color = cv2.imread(str(seq / f"{stem}.color.jpg"))[:, :, ::-1].copy()
        frames.append((depth, color, np.loadtxt(seq / f"{stem}.pose.txt")))
    return frames


@pytest.mark.slow
def test_real_kinect_frames_agree_with_open3d(data_dir: Path) -> None:
    import open3d as o3d
    import open3d.core as o3c

    from meshwright.core.mesh import Mesh

    voxel, n = 0.008, 30
    K = np.array([[585.0, 0, 320.0], [0, 585.0, 240.0], [0, 0, 1]])
    frames = _seven_scenes(data_dir, n)
    vol = TSDFVolume(voxel, trunc=5 * voxel, max_depth=4.0)
    vbg = o3d.t.geometry.VoxelBlockGrid(
        attr_names=("tsdf", "weight", "color"),
        attr_dtypes=(o3c.float32, o3c.float32, o3c.float32),
        attr_channels=((1), (1), (3)),
        voxel_size=voxel, block_resolution=16, block_count=4000,
    )  # fmt: skip
    intr = o3c.Tensor(K, o3c.float64)
    for depth, color, pose in frames:
        vol.integrate(depth.astype(np.float32) / 1000.0, K, pose, color)
        dimg, cimg = (
            o3d.t.geometry.Image(o3c.Tensor(depth)),
            o3d.t.geometry.Image(o3c.Tensor(color)),
        )
        extr = o3c.Tensor(np.linalg.inv(pose), o3c.float64)
        blocks = vbg.compute_unique_block_coordinates(dimg, intr, extr, 1000.0, 4.0, 5.0)
        vbg.integrate(blocks, dimg, cimg, intr, intr, extr, 1000.0, 4.0, 5.0)
    ours = vol.extract_mesh()
    legacy = vbg.extract_triangle_mesh().to_legacy()
    theirs = Mesh(np.asarray(legacy.vertices), np.asarray(legacy.triangles).astype(np.int64))
    assert ours.n_faces > 100_000
    d_ours = point_to_mesh_distances(ours.vertices, theirs)
    d_theirs = point_to_mesh_distances(theirs.vertices, ours)
    assert np.median(d_ours) < 0.5 * voxel
    assert np.median(d_theirs) < 0.5 * voxel
    # the raycast of a fused view agrees with that frame's measured depth
    depth, _, pose = frames[n // 2]
    maps = vol.raycast(K, pose, 640, 480)
    measured = depth.astype(np.float32) / 1000.0
    both = maps.valid & (measured > 0)
    assert both.sum() > 0.8 * (measured > 0).sum()
    assert np.median(np.abs(maps.depth[both] - measured[both])) < 0.5 * voxel
