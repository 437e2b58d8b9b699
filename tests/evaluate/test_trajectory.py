"""Trajectory accuracy: ATE (first-pose and se3 alignment) and RPE on known offsets."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from meshwright.core import RigidTransform, TooFewPointsError, ValidationError
from meshwright.core.frames import Trajectory
from meshwright.evaluate import (
    absolute_trajectory_error,
    align_trajectory,
    position_errors,
    relative_pose_error,
)


def _pose(rotvec: np.ndarray, t: np.ndarray) -> np.ndarray:
    M = np.eye(4)
    M[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
    M[:3, 3] = t
    return M


def _truth(n: int = 30, seed: int = 0) -> np.ndarray:
    """A camera walking a curve and turning."""
    rng = np.random.default_rng(seed)
    s = np.linspace(0, 1, n)
    pos = np.column_stack([2 * np.cos(3 * s), 2 * np.sin(3 * s), 0.3 * s])
    return np.stack([_pose(rng.normal(0, 0.5, 3), p) for p in pos])


def test_ate_of_a_constant_offset_after_the_first_frame() -> None:
    truth = _truth()
    est = truth.copy()
    est[1:, :3, 3] += [0.03, 0.0, 0.04]  # 5 cm off from frame 1 on
    n = len(truth)
    for align in ("first", "none"):
        ate = absolute_trajectory_error(est, truth, align=align)
        assert ate["rmse"] == pytest.approx(0.05 * np.sqrt((n - 1) / n), abs=1e-12)
        assert ate["mean"] == pytest.approx(0.05 * (n - 1) / n, abs=1e-12)
        assert ate["median"] == pytest.approx(0.05, abs=1e-12)
        assert ate["max"] == pytest.approx(0.05, abs=1e-12)
        assert set(ate) == {"rmse", "mean", "median", "max"}
    # a pure translation of all positions: the se3 alignment explains all but the first
    se3 = absolute_trajectory_error(est, truth, align="se3")
    assert se3["rmse"] < absolute_trajectory_error(est, truth)["rmse"]


def test_ate_removes_a_world_motion() -> None:
    truth = _truth()
    W = _pose(np.array([0.1, -0.4, 0.7]), np.array([3.0, -1.0, 0.5]))
    est = np.einsum("ij,njk->nik", W, truth)
    for align in ("first", "se3"):
        assert absolute_trajectory_error(est, truth, align=align)["rmse"] < 1e-12
        M = align_trajectory(est, truth, align=align)
        np.testing.assert_allclose(M, np.linalg.inv(W), atol=1e-12)
    assert absolute_trajectory_error(est, truth, align="none")["rmse"] > 1.0
    # a first pose turned by 2 degrees: "first" carries it to every frame, se3 does not
    est2 = truth.copy()
    est2[0] = _pose(np.radians([0, 0, 2.0]), np.zeros(3)) @ truth[0]
    # (frame 0 sits 2 m from the world origin: turned about it, it moves by 7 cm)
    first = absolute_trajectory_error(est2, truth, align="first")
    assert first["median"] > 0.06  # every frame turned away by 2 degrees
    se3 = absolute_trajectory_error(est2, truth, align="se3")
    assert se3["median"] < 0.01 and se3["rmse"] < first["rmse"] / 4


def test_rpe_of_a_known_drift() -> None:
    """Each estimated step = true step then 1 cm forward and 0.5 deg about z."""
    truth = _truth()
    D = _pose(np.radians([0.0, 0.0, 0.5]), np.array([0.0, 0.0, 0.01]))
    est = [truth[0]]
    for i in range(1, len(truth)):
        est.append(est[-1] @ np.linalg.inv(truth[i - 1]) @ truth[i] @ D)
    rpe = relative_pose_error(np.stack(est), truth)
    assert rpe["translation_rmse"] == pytest.approx(0.01, abs=1e-9)
    assert rpe["translation_max"] == pytest.approx(0.01, abs=1e-9)
    assert rpe["rotation_rmse_deg"] == pytest.approx(0.5, abs=1e-6)
    assert rpe["pairs"] == len(truth) - 1
    # over 2 frames of a screw motion along z (which commutes with D): D twice
    S = _pose(np.radians([0.0, 0.0, 3.0]), np.array([0.0, 0.0, 0.1]))
    screw = [np.eye(4)]
    drifted = [np.eye(4)]
    for _ in range(10):
        screw.append(screw[-1] @ S)
        drifted.append(drifted[-1] @ S @ D)
    rpe2 = relative_pose_error(np.stack(drifted), np.stack(screw), delta=2)
    assert rpe2["rotation_rmse_deg"] == pytest.approx(1.0, abs=1e-6)
    assert rpe2["translation_rmse"] == pytest.approx(0.02, abs=1e-9)
    # a perfect trajectory in another world frame has no relative error
    W = _pose(np.array([0.3, 0.2, 0.1]), np.array([1.0, 2.0, 3.0]))
    moved = np.einsum("ij,njk->nik", W, truth)
    assert relative_pose_error(moved, truth)["translation_rmse"] < 1e-12


def test_missing_frames_and_trajectory_input() -> None:
    truth = _truth(10)
    est = truth.copy()
    est[1:, :3, 3] += [0.0, 0.02, 0.0]
    est[4] = np.nan  # a frame tracking did not place
    ate = absolute_trajectory_error(est, truth)
    err = position_errors(est, truth)
    assert np.isnan(err[4]) and np.isfinite(np.delete(err, 4)).all()
    np.testing.assert_allclose(np.delete(err, 4), [0.0] + [0.02] * 8, atol=1e-12)
    assert ate["rmse"] == pytest.approx(0.02 * np.sqrt(8 / 9), abs=1e-12)
    assert relative_pose_error(est, truth)["pairs"] == 7  # pairs (3, 4) and (4, 5) dropped
    tr = Trajectory([RigidTransform.from_matrix(m) for m in truth])
    assert absolute_trajectory_error(tr, truth)["rmse"] < 1e-12


def test_bad_input() -> None:
    truth = _truth(5)
    with pytest.raises(ValidationError, match=r"`estimated` has 4 poses but `truth` 5"):
        absolute_trajectory_error(truth[:4], truth)
    with pytest.raises(ValidationError, match=r"\(n, 4, 4\) camera-to-world poses"):
        absolute_trajectory_error(np.zeros((5, 3, 4)), truth)
    with pytest.raises(ValidationError, match=r"`align` must be 'first', 'se3' or 'none'"):
        absolute_trajectory_error(truth, truth, align="sim3")  # type: ignore[arg-type]
    with pytest.raises(TooFewPointsError, match=r"no pair of frames 5 apart"):
        relative_pose_error(truth, truth, delta=5)
    with pytest.raises(ValidationError, match=r"`delta` must be an integer >= 1"):
        relative_pose_error(truth, truth, delta=0)
    with pytest.raises(TooFewPointsError, match=r"no frame has both"):
        absolute_trajectory_error(np.full((5, 4, 4), np.nan), truth)
