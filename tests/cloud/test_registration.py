"""Registration: ICP against PCL's reference, global registration, six bunny scans vs bun.conf,
invariance under rigid motions, failure detection on clouds without overlap, bad input."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import typer
from scipy.spatial.transform import Rotation
from typer.testing import CliRunner

from meshwright.cli.register import register
from meshwright.cloud.global_registration import (
    auto_voxel,
    prepare_scan,
    register_global,
    working_length,
)
from meshwright.cloud.icp import check_alignment, icp, icp_coarse_to_fine
from meshwright.cloud.multiscan import pairs_to_retry, register_scans
from meshwright.cloud.spacing import point_spacing
from meshwright.core.errors import TooFewPointsError, ValidationError
from meshwright.core.pointcloud import PointCloud
from meshwright.core.transform import RigidTransform
from meshwright.io import load, save

NAMES = ["bun000.ply", "bun045.ply", "bun090.ply", "bun180.ply", "bun270.ply", "bun315.ply"]


def _bunny_gt(folder: Path) -> dict[str, RigidTransform]:
    """bun.conf poses (scan -> world): p_world = R(q)^T p + t, as the data README says."""
    out = {}
    for line in (folder / "bun.conf").read_text().splitlines():
        f = line.split()
        if f and f[0] == "bmesh":
            R = Rotation.from_quat(np.array(f[5:9], float)).as_matrix()
            out[f[1]] = RigidTransform(R.T, np.array(f[2:5], float))
    return out


def _down(cloud: PointCloud, voxel: float) -> PointCloud:
    return PointCloud.from_open3d(cloud.to_open3d().voxel_down_sample(voxel), unit=cloud.unit)


def _err(a: RigidTransform, b: RigidTransform) -> tuple[float, float]:
    d = a.inverse() @ b
    return float(np.degrees(d.rotation_angle())), float(np.linalg.norm(d.t))


@pytest.fixture(scope="module")
def bunny(data_dir: Path) -> tuple[list[PointCloud], dict[str, RigidTransform]]:
    folder = data_dir / "scans" / "stanford_bunny"
    return [load(folder / n) for n in NAMES], _bunny_gt(folder)


def test_convention_of_bun_conf_fits_the_reconstruction(data_dir: Path) -> None:
    from scipy.spatial import cKDTree

    folder = data_dir / "scans" / "stanford_bunny"
    gt = _bunny_gt(folder)
    zipper = load(folder / "reconstruction" / "bun_zipper.ply")
    tree = cKDTree(getattr(zipper, "vertices", getattr(zipper, "points", None)))
    scan = _down(load(folder / "bun045.ply"), 0.002)
    d, _ = tree.query(gt["bun045.ply"].apply(scan.points))
    assert np.median(d) < 1e-3


@pytest.mark.parametrize("backend", ["legacy", "tensor"])
def test_icp_reproduces_pcl_reference(data_dir: Path, backend: str) -> None:
    folder = data_dir / "scans" / "pcl"
    src = load(folder / "bun0.pcd").replace(normals=None, attributes={})
    tgt = load(folder / "bun4.pcd").replace(normals=None, attributes={})
    r = icp(
        src,
        tgt,
        max_distance=0.05,
        method="point_to_point",
        kernel="none",
        max_iterations=50,
        backend=backend,  # type: ignore[arg-type]
    )
    R_pcl = np.array(
        [[0.8806, 0.0365, -0.4724], [-0.0235, 0.9992, 0.0333], [0.4732, -0.0182, 0.8808]]
    )
    t_pcl = np.array([0.0345, -0.0015, 0.0412])
    assert np.abs(r.transform.R - R_pcl).max() < 1e-3
    assert np.abs(r.transform.t - t_pcl).max() < 1e-3
    assert r.correspondences > 300
    if backend == "tensor":
        assert r.iterations is not None and 1 <= r.iterations <= 50 and r.converged
    else:
        assert r.iterations is None
    assert r.ok, r.reasons


@pytest.mark.parametrize(
    ("method", "kernel", "radius"),
    [
        ("point_to_plane", "tukey", 0.01),
        ("point_to_plane", "huber", 0.01),
        ("point_to_plane", "none", 0.01),
        # point-to-point is biased by partial overlap when the capture radius is wide
        # (1.8 deg at 10 mm on this pair): it needs a tight radius
        ("point_to_point", "none", 0.003),
    ],
)
def test_icp_from_near_guess_recovers_ground_truth(bunny, method, kernel, radius) -> None:
    clouds, gt = bunny
    src, tgt = _down(clouds[1], 0.002), _down(clouds[0], 0.002)
    truth = gt["bun000.ply"].inverse() @ gt["bun045.ply"]
    guess = RigidTransform.from_rotvec([0.0, 0.05, 0.0], [0.003, 0.0, 0.0]) @ truth
    r = icp(
        src,
        tgt,
        max_distance=radius,
        init=guess,
        method=method,
        kernel=kernel,
        max_iterations=100,
    )
    angle, shift = _err(truth, r.transform)
    assert angle < 0.5 and shift < 1e-3, (angle, shift)
    assert r.ok and r.check is not None and r.check.overlap_source > 0.5


def test_global_registration_is_invariant_to_rigid_motion(bunny) -> None:
    clouds, gt = bunny
    src, tgt = _down(clouds[1], 0.0015), _down(clouds[0], 0.0015)
    truth = gt["bun000.ply"].inverse() @ gt["bun045.ply"]
    rng = np.random.default_rng(7)
    Ms = RigidTransform(Rotation.random(random_state=rng).as_matrix(), rng.normal(0, 0.3, 3))
    Mt = RigidTransform(Rotation.random(random_state=rng).as_matrix(), rng.normal(0, 0.3, 3))
    r0 = register_global(src, tgt)
    r1 = register_global(src.transformed(Ms), tgt.transformed(Mt))
    assert r0.ok and r1.ok, (r0.reasons, r1.reasons)
    back = Mt.inverse() @ r1.transform @ Ms  # moved result expressed in the original frames
    for r in (r0.transform, back):
        angle, shift = _err(truth, r)
        assert angle < 0.5 and shift < 1e-3, (angle, shift)
    angle, shift = _err(r0.transform, back)
    assert angle < 0.2 and shift < 5e-4


def test_multiscan_is_invariant_to_rigid_motion_of_each_scan(bunny) -> None:
    clouds, _ = bunny
    scans = [_down(clouds[k], 0.002) for k in (0, 1, 5)]
    rng = np.random.default_rng(11)
    moves = [
        RigidTransform(Rotation.random(random_state=rng).as_matrix(), rng.normal(0, 0.2, 3))
        for _ in scans
    ]
    r0 = register_scans(scans)
    r1 = register_scans([c.transformed(m) for c, m in zip(scans, moves, strict=True)])
    assert r0.ok and r1.ok, (r0.reasons, r1.reasons)
    for k in range(3):
        # moved scan k -> moved scan 0 frame  ==  M0 . Q_k . Mk^-1
        expected = moves[0] @ r0.poses[k] @ moves[k].inverse()
        angle, shift = _err(expected, r1.poses[k])
        assert angle < 0.1 and shift < 2e-4, (k, angle, shift)


def test_global_registration_repeats_exactly_with_a_seed(bunny) -> None:
    clouds, _ = bunny
    src, tgt = _down(clouds[5], 0.002), _down(clouds[0], 0.002)
    a = register_global(src, tgt, seed=5, check_reverse=False)
    b = register_global(src, tgt, seed=5, check_reverse=False)
    # Open3D's RANSAC runs on several threads, so the seed fixes the draws but not their
    # order; after ICP the two runs agree far below the noise
    angle, shift = _err(a.transform, b.transform)
    assert angle < 0.01 and shift < 1e-5


@pytest.mark.parametrize("method", ["ransac", "fgr", "auto"])
def test_no_overlap_is_reported_as_failure_by_both_methods(bunny, method: str) -> None:
    clouds, _ = bunny
    scan = _down(clouds[0], 0.0015)
    x = scan.points[:, 0]
    m = float(np.median(x))
    r = register_global(scan.select(x < m - 0.02), scan.select(x > m + 0.02), method=method)  # type: ignore[arg-type]
    assert not r.ok and r.reasons


def test_no_overlap_is_reported_as_failure(bunny) -> None:
    clouds, _ = bunny
    scan = _down(clouds[0], 0.0015)
    x = scan.points[:, 0]
    m = float(np.median(x))
    left, right = scan.select(x < m - 0.02), scan.select(x > m + 0.02)
    r = register_global(left, right)
    assert not r.ok
    assert r.reasons
    # fitness alone would not have said so: a third of the points found a partner
    assert r.fitness > 0.1


def test_multiscan_with_an_unrelated_scan_leaves_it_unplaced(bunny) -> None:
    clouds, _ = bunny
    a, b = _down(clouds[0], 0.002), _down(clouds[1], 0.002)
    rng = np.random.default_rng(3)
    # a plane patch with nothing in common with the bunny
    plane = np.c_[rng.uniform(0, 0.15, (3000, 2)), rng.normal(0, 1e-4, 3000)]
    r = register_scans([a, b, PointCloud(plane)], voxel=0.004)
    assert r.placed.tolist()[:2] == [True, True]
    assert not r.placed[2] and not r.ok
    assert any("scan 2" in reason for reason in r.reasons)


def test_bad_input_raises() -> None:
    good = PointCloud(np.random.default_rng(0).normal(size=(100, 3)))
    with pytest.raises(TooFewPointsError, match="source"):
        icp(PointCloud(np.zeros((0, 3))), good, max_distance=0.1)
    with pytest.raises(TooFewPointsError, match="identical"):
        register_global(PointCloud(np.ones((50, 3))), good)
    with pytest.raises(ValidationError, match="non-finite"):
        PointCloud(np.full((20, 3), np.nan))
    with pytest.raises(ValidationError, match="max_distance"):
        icp(good, good, max_distance=float("nan"))
    with pytest.raises(ValidationError, match="at least 2"):
        register_scans([good])
    with pytest.raises(ValidationError, match="kernel"):
        icp(good, good, max_distance=0.1, kernel="cauchy")  # type: ignore[arg-type]


@pytest.mark.slow
def test_six_bunny_scans_match_bun_conf(bunny) -> None:
    clouds, gt = bunny
    scans = [_down(c, 0.001) for c in clouds]
    r = register_scans(scans)
    assert r.ok, r.reasons
    assert r.placed.all()
    errors = {}
    for k, name in enumerate(NAMES):
        truth = gt[NAMES[0]].inverse() @ gt[name]
        errors[name] = _err(truth, r.poses[k])
    print(
        "per-scan error (deg, mm):",
        {n: (round(a, 3), round(s * 1e3, 3)) for n, (a, s) in errors.items()},
    )
    for name, (angle, shift) in errors.items():
        assert angle < 0.5 and shift < 1e-3, (name, angle, shift)


@pytest.mark.slow
def test_register_cli_writes_poses_merged_and_report(bunny, tmp_path: Path) -> None:
    clouds, gt = bunny
    paths = []
    for k in (0, 1, 5):
        p = tmp_path / NAMES[k]
        save(_down(clouds[k], 0.0015), p)
        paths.append(str(p))
    app = typer.Typer()
    register(app)

    @app.callback()
    def _root() -> None:
        pass

    out = tmp_path / "out"
    res = CliRunner().invoke(app, ["register", *paths, "--out", str(out), "--no-render"])
    assert res.exit_code == 0, res.output
    doc = json.loads((out / "poses.json").read_text())
    assert doc["direction"] == "scan -> reference (p_ref = T @ p_scan)"
    assert doc["reference"] == NAMES[0] and doc["unit"] is None
    poses = doc["poses"]
    assert list(poses) == [NAMES[0], NAMES[1], NAMES[5]]
    assert np.allclose(poses[NAMES[0]], np.eye(4))
    truth = gt[NAMES[0]].inverse() @ gt[NAMES[5]]
    angle, shift = _err(truth, RigidTransform.from_matrix(poses[NAMES[5]]))
    assert angle < 0.5 and shift < 1e-3
    merged = load(out / "merged.ply")
    assert len(merged) == sum(len(load(p)) for p in paths)
    assert np.array_equal(np.bincount(merged.attributes["scan"]), [len(load(p)) for p in paths])
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["register"]["ok"] is True
    assert "bun045.ply->bun000.ply" in metrics["register"]["pairs"]
    assert (out / "report.html").is_file()


def test_pairs_to_retry_skips_failed_pairs_between_well_connected_scans() -> None:
    ok, bad = SimpleNamespace(ok=True), SimpleNamespace(ok=False)
    # scans 0-1-2 form a triangle of trusted pairs; 3 hangs on one pair; 4 has none
    results = {
        (0, 1): ok,
        (0, 2): ok,
        (1, 2): ok,
        (2, 3): ok,
        (0, 3): bad,  # 3 has a single trusted pair: retry
        (1, 4): bad,  # 4 is disconnected: retry
        (0, 4): bad,
        (1, 3): bad,
        (5, 6): bad,
        (0, 5): ok,
        (5, 1): ok,
        (6, 0): ok,
        (6, 2): ok,
    }
    retry = pairs_to_retry(7, results)  # type: ignore[arg-type]
    assert retry == [(0, 3), (1, 4), (0, 4), (1, 3)]
    assert pairs_to_retry(7, results, min_edges=1) == [(1, 4), (0, 4)]  # type: ignore[arg-type]


# PCL's ICP test expects this bun0 -> bun4 matrix (point-to-point, 5 cm, 50 iterations)
R_PCL = np.array([[0.8806, 0.0365, -0.4724], [-0.0235, 0.9992, 0.0333], [0.4732, -0.0182, 0.8808]])
T_PCL = np.array([0.0345, -0.0015, 0.0412])


def _pcl_reference() -> RigidTransform:
    """PCL's printed matrix projected onto the nearest rotation (it has 4 decimals)."""
    U, _, Vt = np.linalg.svd(R_PCL)
    return RigidTransform(U @ Vt, T_PCL)


@pytest.fixture(scope="module")
def pcl_pair(data_dir: Path) -> tuple[PointCloud, PointCloud, RigidTransform]:
    """PCL's bun0/bun4 (397 / 361 points, thinned bun000 / bun045) without their normals, and
    the true bun0 -> bun4 motion from bun.conf."""
    folder = data_dir / "scans" / "pcl"
    a = load(folder / "bun0.pcd").replace(normals=None, attributes={})
    b = load(folder / "bun4.pcd").replace(normals=None, attributes={})
    gt = _bunny_gt(data_dir / "scans" / "stanford_bunny")
    return a, b, gt["bun045.ply"].inverse() @ gt["bun000.ply"]


def test_pcl_reference_matrix_is_biased_against_bun_conf(pcl_pair) -> None:
    _, _, truth = pcl_pair
    angle, shift = _err(truth, _pcl_reference())
    # PCL's expected result is a point-to-point ICP from the identity with a 5 cm capture
    # radius; on a partial overlap that is biased: 6.5 deg / 3.9 mm from the true pose
    assert 6.0 < angle < 7.0 and 3e-3 < shift < 5e-3, (angle, shift)


def test_sparse_scans_scale_radii_to_their_spacing(pcl_pair, bunny) -> None:
    a, b, _ = pcl_pair
    v = auto_voxel([a, b])
    assert v < point_spacing(a.points)  # the 4.2 mm voxel does not thin a 6 mm scan
    prepared = prepare_scan(a, voxel=v, fine_voxel=v / 3)
    assert prepared.length == pytest.approx(1.25 * point_spacing(prepared.coarse.points))
    assert prepared.fine_length == pytest.approx(1.25 * point_spacing(prepared.fine.points))
    # a dense scan keeps its voxel at both levels
    dense = _down(bunny[0][0], 0.001)
    vd = auto_voxel([dense])
    p = prepare_scan(dense, voxel=vd, fine_voxel=vd / 3)
    assert p.length == vd and p.fine_length == vd / 3
    assert working_length(dense.points, 0.01) == 0.01


@pytest.mark.slow
def test_register_scans_places_pcl_pair(pcl_pair) -> None:
    a, b, truth = pcl_pair
    r = register_scans([a, b])
    assert r.ok and r.placed.all(), r.reasons
    got = r.poses[1].inverse()  # poses map bun4 into bun0's frame
    angle, shift = _err(truth, got)
    pcl_gap = np.abs(got.R - R_PCL).max()
    print(
        f"PCL pair: {angle:.3f} deg, {shift * 1e3:.3f} mm from bun.conf; |R - R_PCL| {pcl_gap:.4f}"
    )
    assert angle < 0.5 and shift < 1e-3, (angle, shift)
    # closer to the truth than PCL's own reference
    assert angle < _err(truth, _pcl_reference())[0] / 10


def test_icp_coarse_to_fine_beats_one_wide_radius(pcl_pair) -> None:
    a, b, truth = pcl_pair
    s = max(point_spacing(a.points), point_spacing(b.points))
    one = icp(a, b, max_distance=5 * s)
    staged, radii = icp_coarse_to_fine(a, b, max_distance=5 * s, stages=3, min_distance=1.5 * s)
    assert radii == pytest.approx([5 * s, 2.5 * s, 1.5 * s])
    e_one, e_staged = _err(truth, one.transform), _err(truth, staged.transform)
    assert e_staged[0] < 0.75 and e_staged[1] < 1e-3, e_staged
    assert e_staged[0] < e_one[0] / 1.5, (e_one, e_staged)
    assert staged.ok and staged.check is not None


def test_normal_check_follows_the_normals_noise() -> None:
    rng = np.random.default_rng(5)
    xy = rng.uniform(-1, 1, (3000, 2))
    pts = np.c_[xy, 0.3 * xy[:, 0] ** 2 + 0.2 * xy[:, 1] ** 2]
    true_n = np.c_[-0.6 * xy[:, 0], -0.4 * xy[:, 1], np.ones(3000)]
    true_n /= np.linalg.norm(true_n, axis=1, keepdims=True)

    def noisy(sigma: float) -> np.ndarray:
        n = true_n + rng.normal(0, sigma, true_n.shape)
        return n / np.linalg.norm(n, axis=1, keepdims=True)

    normals = noisy(0.3)
    src = PointCloud(pts[:1500], normals=normals[:1500])
    tgt = PointCloud(pts[1500:], normals=normals[1500:])
    chk = check_alignment(src, tgt, RigidTransform.identity(), max_distance=0.1)
    # noisy normals: below the clean-data bar of 60 %, but neighbours within one scan agree
    # no better, so the bar follows them down and the true alignment passes
    assert chk.normal_agreement < 0.6 and chk.normal_consistency < 0.75
    assert chk.normal_required == pytest.approx(max(0.75 * chk.normal_consistency, 0.4))
    assert chk.ok, chk.reasons
    # normals that are pure noise: the bar stops at 40 % and the check fails
    rand = rng.normal(size=(3000, 3))
    rand /= np.linalg.norm(rand, axis=1, keepdims=True)
    bad = check_alignment(
        src.replace(normals=rand[:1500]),
        tgt.replace(normals=rand[1500:]),
        RigidTransform.identity(),
        max_distance=0.1,
    )
    assert bad.normal_required == 0.4 and not bad.ok
    assert any("lowered from 60%" in r for r in bad.reasons), bad.reasons
    # clean normals keep the 60 % bar
    clean = check_alignment(
        src.replace(normals=true_n[:1500]),
        tgt.replace(normals=true_n[1500:]),
        RigidTransform.identity(),
        max_distance=0.1,
    )
    assert clean.normal_required == 0.6 and clean.ok


def test_a_voxel_leaving_too_few_points_is_a_clear_error(pcl_pair) -> None:
    a, b, _ = pcl_pair
    with pytest.raises(ValidationError, match=r"`voxel` 0.059 leaves 17 of 361 points of scan 1"):
        register_scans([a, b], voxel=0.059)
    with pytest.raises(ValidationError, match=r"leaves .* use a smaller voxel"):
        prepare_scan(b, voxel=0.5, fine_voxel=0.1)
    with pytest.raises(ValidationError, match="leaves"):
        register_global(a, b, voxel=1.0)
    with pytest.raises(TooFewPointsError, match="at least 20"):
        prepare_scan(a.select(np.arange(15)), voxel=0.004, fine_voxel=0.001)


@pytest.mark.slow
def test_unplaced_first_scan_puts_poses_in_the_reference_frame(bunny) -> None:
    clouds, gt = bunny
    a, b = _down(clouds[0], 0.002), _down(clouds[1], 0.002)
    rng = np.random.default_rng(3)
    plane = PointCloud(np.c_[rng.uniform(0, 0.15, (3000, 2)), rng.normal(0, 1e-4, 3000)])
    r = register_scans([plane, a, b], voxel=0.004)
    assert r.placed.tolist() == [False, True, True] and not r.ok
    assert r.frame in (1, 2) and r.frame == r.reference
    assert r.poses[r.frame] == RigidTransform.identity()
    other = 3 - r.frame
    names = {1: NAMES[0], 2: NAMES[1]}
    truth = gt[names[r.frame]].inverse() @ gt[names[other]]
    angle, shift = _err(truth, r.poses[other])
    assert angle < 0.5 and shift < 1e-3, (angle, shift)
    assert any("frame of scan" in reason for reason in r.reasons)
