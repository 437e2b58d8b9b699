"""``register``, ``cloud icp``, ``cloud transform`` and ``cloud merge`` on real scans: PCL's
bun0/bun4 pair against bun.conf and PCL's expected matrix, the poses.json layout (current and
old), matrix checks, exit codes 0/2/3."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from meshwright.core.pointcloud import PointCloud
from meshwright.core.transform import RigidTransform
from meshwright.io import load, save
from meshwright.io.poses import read_matrix_text, read_poses
from tests.cli.runner import run

R_PCL = np.array([[0.8806, 0.0365, -0.4724], [-0.0235, 0.9992, 0.0333], [0.4732, -0.0182, 0.8808]])
T_PCL = np.array([0.0345, -0.0015, 0.0412])


def flat(text: str) -> str:
    """Help text without rich's boxes and line breaks."""
    return " ".join(text.replace("│", " ").split())


def _err(a: RigidTransform, b: RigidTransform) -> tuple[float, float]:
    d = a.inverse() @ b
    return float(np.degrees(d.rotation_angle())), float(np.linalg.norm(d.t))


@pytest.fixture(scope="module")
def pcl(data_dir: Path) -> tuple[Path, Path, RigidTransform]:
    """bun0.pcd, bun4.pcd and the true bun0 -> bun4 motion (bun.conf: bun0 = thinned bun000,
    bun4 = thinned bun045)."""
    poses = {}
    for line in (data_dir / "scans" / "stanford_bunny" / "bun.conf").read_text().splitlines():
        f = line.split()
        if f and f[0] == "bmesh":
            R = Rotation.from_quat(np.array(f[5:9], float)).as_matrix()
            poses[f[1]] = RigidTransform(R.T, np.array(f[2:5], float))
    folder = data_dir / "scans" / "pcl"
    truth = poses["bun045.ply"].inverse() @ poses["bun000.ply"]
    return folder / "bun0.pcd", folder / "bun4.pcd", truth


@pytest.mark.slow
def test_register_places_pcl_pair_with_documented_poses(pcl, tmp_path: Path, capsys) -> None:
    bun0, bun4, truth = pcl
    out = tmp_path / "reg"
    code, stdout, err = run(capsys, "register", bun0, bun4, "--out", out, "--no-render")
    assert code == 0, err
    assert "registered 2 of 2 scans into the frame of bun0.pcd" in stdout
    doc = json.loads((out / "poses.json").read_text())
    assert set(doc) == {"direction", "reference", "unit", "poses"}
    assert doc["direction"] == "scan -> reference (p_ref = T @ p_scan)"
    assert doc["reference"] == "bun0.pcd" and doc["unit"] is None
    assert np.array_equal(doc["poses"]["bun0.pcd"], np.eye(4))
    got = RigidTransform.from_matrix(doc["poses"]["bun4.pcd"]).inverse()  # bun0 -> bun4
    angle, shift = _err(truth, got)
    assert angle < 0.5 and shift < 1e-3, (angle, shift)
    merged = load(out / "merged.ply")
    assert np.bincount(merged.attributes["scan"]).tolist() == [397, 361]
    metrics = json.loads((out / "metrics.json").read_text())
    pair = metrics["register"]["pairs"]["bun4.pcd->bun0.pcd"]
    assert pair["ok"] and pair["normal_agreement"] >= pair["normal_required"]
    assert "bun4.pcd" in (out / "report.html").read_text()


def test_register_refuses_a_voxel_leaving_too_few_points(pcl, tmp_path: Path, capsys) -> None:
    bun0, bun4, _ = pcl
    out = tmp_path / "reg"
    code, _, err = run(capsys, "register", bun0, bun4, "--voxel", "0.059", "--out", out)
    assert code == 2
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: `voxel` 0.059 leaves 17 of 361 points")
    assert "bun4.pcd" in lines[0] and not out.exists()


def test_help_states_the_direction_of_poses(capsys) -> None:
    code, text, _ = run(capsys, "register", "--help")
    assert code == 0 and "p_ref = T @ p_scan" in flat(text)
    code, text, _ = run(capsys, "cloud", "icp", "--help")
    assert code == 0 and "p_target = T @ p_source" in flat(text)
    code, text, _ = run(capsys, "cloud", "transform", "--help")
    assert code == 0 and "scan -> reference, p_ref = T @ p_scan" in flat(text)


def test_cloud_icp_reproduces_pcl_reference(pcl, tmp_path: Path, capsys) -> None:
    bun0, bun4, _ = pcl
    out = tmp_path / "aligned.ply"
    code, stdout, err = run(
        capsys, "cloud", "icp", bun0, bun4, "--method", "point-to-point",
        "--max-distance", "0.05", "--iterations", "50", "--stages", "1", "--out", out,
    )  # fmt: skip
    assert code == 0, err
    assert "checks passed" in stdout
    M = read_matrix_text(tmp_path / "aligned.matrix.txt")
    assert np.abs(M[:3, :3] - R_PCL).max() < 1e-3 and np.abs(M[:3, 3] - T_PCL).max() < 1e-3
    assert np.allclose(load(out).points, RigidTransform.from_matrix(M).apply(load(bun0).points))
    m = json.loads((tmp_path / "aligned.metrics.json").read_text())["icp"]
    assert m["direction"] == "source -> target (p_target = T @ p_source)"
    assert m["ok"] is True and m["fitness"] > 0.99 and m["correspondences"] > 390
    assert m["overlap_source"] > 0.9 and m["overlap_target"] > 0.9
    assert m["capture_radii"] == [{"value": 0.05, "unit": ""}]


def test_cloud_icp_default_lands_near_bun_conf(pcl, tmp_path: Path, capsys) -> None:
    bun0, bun4, truth = pcl
    out = tmp_path / "aligned.ply"
    code, _, err = run(capsys, "cloud", "icp", bun0, bun4, "--out", out)
    assert code == 0, err
    assert "note: --max-distance" in err  # the chosen radius is stated
    M = read_matrix_text(tmp_path / "aligned.matrix.txt")
    angle, shift = _err(truth, RigidTransform.from_matrix(M))
    # PCL's reference is 6.5 deg from bun.conf; coarse-to-fine point-to-plane 0.5 deg
    assert angle < 0.75 and shift < 1e-3, (angle, shift)
    m = json.loads((tmp_path / "aligned.metrics.json").read_text())["icp"]
    assert len(m["capture_radii"]) == 3


def test_cloud_icp_failed_check_writes_outputs_and_exits_3(pcl, tmp_path: Path, capsys) -> None:
    bun0, bun4, _ = pcl
    out = tmp_path / "aligned.ply"
    # from the identity a 1 cm capture radius cannot reach the 28 deg rotation: ICP stops in
    # a wrong pose, which the normal check catches
    code, _, err = run(
        capsys, "cloud", "icp", bun0, bun4, "--max-distance", "0.01", "--stages", "1",
        "--out", out,
    )  # fmt: skip
    assert code == 3, err
    last = [ln for ln in err.splitlines() if ln.strip()][-1]
    assert last.startswith("failed: ICP alignment failed its checks: only")
    assert out.is_file() and (tmp_path / "aligned.matrix.txt").is_file()
    m = json.loads((tmp_path / "aligned.metrics.json").read_text())
    assert m["status"] == "failed" and m["icp"]["ok"] is False
    code, _, err = run(
        capsys, "cloud", "icp", bun0, bun4, "--max-distance", "0.01", "--stages", "1",
        "--out", out, "--allow-failed",
    )  # fmt: skip
    assert code == 0 and "warning: result failed its check (allowed)" in err


@pytest.fixture()
def cloud_file(tmp_path: Path) -> Path:
    rng = np.random.default_rng(2)
    cloud = PointCloud(rng.normal(size=(50, 3)), normals=np.tile([0.0, 0.0, 1.0], (50, 1)))
    path = tmp_path / "scan.ply"
    save(cloud, path)
    return path


def test_cloud_transform_by_matrix_and_by_poses(cloud_file: Path, tmp_path: Path, capsys) -> None:
    T = RigidTransform.from_rotvec([0.1, -0.4, 0.3], [1.0, 2.0, -0.5])
    pts = load(cloud_file).points
    text = tmp_path / "M.txt"
    rows = T.as_matrix()[:3]
    text.write_text(
        "# a 3x4 matrix\n" + "\n".join(", ".join(repr(float(v)) for v in r) for r in rows) + "\n"
    )
    out = tmp_path / "moved.ply"
    code, stdout, err = run(
        capsys, "cloud", "transform", cloud_file, "--matrix", text, "--out", out
    )
    assert code == 0, err
    assert "rigid transform" in stdout
    moved = load(out)
    assert np.allclose(moved.points, T.apply(pts))
    assert np.allclose(moved.normals, T.apply_vectors(np.tile([0.0, 0.0, 1.0], (50, 1))))
    # a poses.json of the current layout: the entry named like IN is picked
    poses = tmp_path / "poses.json"
    doc = {
        "direction": "scan -> reference (p_ref = T @ p_scan)",
        "reference": "ref.ply",
        "unit": None,
        "poses": {"ref.ply": np.eye(4).tolist(), "scan.ply": T.as_matrix().tolist()},
    }
    poses.write_text(json.dumps(doc))
    code, _, err = run(capsys, "cloud", "transform", cloud_file, "--poses", poses, "--out", out)
    assert code == 0, err
    assert np.allclose(load(out).points, T.apply(pts))
    # the old bare mapping, an entry by --name, and the inverse
    old = tmp_path / "old.json"
    old.write_text(json.dumps({"a.ply": T.as_matrix().tolist(), "b.ply": np.eye(4).tolist()}))
    code, _, err = run(
        capsys, "cloud", "transform", cloud_file, "--poses", old, "--name", "a.ply",
        "--invert", "--out", out,
    )  # fmt: skip
    assert code == 0, err
    assert np.allclose(load(out).points, T.inverse().apply(pts))
    assert read_poses(old).poses["a.ply"].shape == (4, 4) and read_poses(old).reference is None
    code, _, err = run(capsys, "cloud", "transform", cloud_file, "--poses", old, "--out", out)
    assert code == 2 and "holds 2 poses (a.ply, b.ply); pick one with --name" in err
    # a similarity is applied with its scale
    S = np.diag([2.0, 2.0, 2.0, 1.0])
    text.write_text(" ".join(map(str, S.ravel())))
    code, stdout, err = run(
        capsys, "cloud", "transform", cloud_file, "--matrix", text, "--out", out
    )
    assert code == 0 and "similarity" in stdout and np.allclose(load(out).points, 2 * pts)


@pytest.mark.parametrize(
    ("numbers", "message"),
    [
        ("1 0 0 0  0 1 0 0  0 0 1 0  0 0 1 1", "has last row 0 0 1 1"),
        ("1 0.3 0 0  0 1 0 0  0 0 1 0", "stretches by"),
        ("-1 0 0 0  0 1 0 0  0 0 1 0", "mirrors space"),
        ("0 0 0 0  0 1 0 0  0 0 1 0", "is singular"),
        ("1 0 0 0  0 1 0 0  0 0 1", "holds 11 numbers"),
        ("1 0 0 x  0 1 0 0  0 0 1 0", "holds 'x'"),
    ],
)
def test_cloud_transform_refuses_bad_matrices(
    cloud_file: Path, tmp_path: Path, capsys, numbers: str, message: str
) -> None:
    text = tmp_path / "M.txt"
    text.write_text(numbers)
    out = tmp_path / "moved.ply"
    code, _, err = run(capsys, "cloud", "transform", cloud_file, "--matrix", text, "--out", out)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 2 and len(lines) == 1 and message in lines[0], err
    assert not out.exists()


@pytest.mark.slow
def test_cloud_merge_fuses_without_chaining(data_dir: Path, tmp_path: Path, capsys) -> None:
    folder = data_dir / "scans" / "stanford_bunny"
    out = tmp_path / "m.ply"
    code, stdout, err = run(
        capsys, "cloud", "merge", folder / "bun000.ply", folder / "bun045.ply",
        "--distance", "0.001", "--out", out,
    )  # fmt: skip
    assert code == 0, err
    # single linkage kept 1,275 of these 80,353 points
    assert stdout.startswith("80,353 points in, 75,988 out: fused 4,365 points (5.4%)")
    assert "above the point spacing of" in err
    m = json.loads((tmp_path / "m.metrics.json").read_text())["merge"]
    assert m["points_out"] == len(load(out)) == 75_988 and m["fused"] == 4_365
    assert m["largest_reach"]["value"] < 0.001 and m["groups_across_inputs"] > 500


def test_cloud_icp_starts_from_the_relative_pose_of_a_poses_file(
    pcl, tmp_path: Path, capsys
) -> None:
    bun0, bun4, truth = pcl
    guess = RigidTransform.from_rotvec([0.0, 0.03, 0.0], [0.002, 0.0, 0.0]) @ truth
    poses = tmp_path / "poses.json"
    doc = {
        "direction": "scan -> reference (p_ref = T @ p_scan)",
        "reference": "ref",
        "unit": None,
        # both scans into a third frame: the guess is inv(T[bun4]) @ T[bun0]
        "poses": {
            "bun0.pcd": RigidTransform.from_rotvec([0.5, 0.1, 0.0], [1.0, 0, 0]).as_matrix(),
            "bun4.pcd": None,
        },
    }
    T0 = RigidTransform.from_matrix(doc["poses"]["bun0.pcd"])
    doc["poses"]["bun4.pcd"] = (T0 @ guess.inverse()).as_matrix().tolist()
    doc["poses"]["bun0.pcd"] = T0.as_matrix().tolist()
    poses.write_text(json.dumps(doc))
    out = tmp_path / "aligned.ply"
    # the 1 cm radius that fails from the identity converges from the relative pose
    code, _, err = run(
        capsys, "cloud", "icp", bun0, bun4, "--init", poses, "--max-distance", "0.01",
        "--stages", "1", "--out", out,
    )  # fmt: skip
    assert code == 0, err
    angle, shift = _err(
        truth, RigidTransform.from_matrix(read_matrix_text(out.with_suffix(".matrix.txt")))
    )
    assert angle < 1.0 and shift < 1e-3, (angle, shift)
    m = json.loads((tmp_path / "aligned.metrics.json").read_text())["icp"]
    assert m["init"]["pose"] == "inv(T[bun4.pcd]) @ T[bun0.pcd]"
    assert np.allclose(m["init"]["matrix"], guess.as_matrix(), atol=1e-9)
    code, _, err = run(
        capsys, "cloud", "icp", bun0, bun0, "--init", tmp_path / "missing.json", "--out", out
    )
    assert code == 2 and err.startswith("error:")
