"""Laser plane calibration (meshwright.laser.plane): accuracy against the true plane,
covariance against Monte Carlo scatter, robust view rejection, JSON round trip, bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

from meshwright.core.errors import DegenerateGeometryError
from meshwright.core.transform import RigidTransform
from meshwright.laser.plane import LaserPlaneFit, calibrate_laser_plane, fit_laser_plane
from tests.laser.synthetic import BOARD, Stripe, angle_deg, board_poses, sensor, stripe_on_board

SIGMA = 0.3  # px, stripe centre noise


def _fit(seed: int, poses: list[RigidTransform], **kw: object) -> LaserPlaneFit:
    cam, n, d = sensor()
    rng = np.random.default_rng(seed)
    stripes = [stripe_on_board(cam, n, d, p, sigma=SIGMA, rng=rng)[0] for p in poses]
    return calibrate_laser_plane(None, cam, BOARD, poses=poses, stripes=stripes, unit="m", **kw)  # type: ignore[arg-type]


def test_plane_recovered_within_noise() -> None:
    _, n, d = sensor()
    fit = _fit(1, board_poses(8))
    assert fit.n_views == 8 and all(v.used for v in fit.views)
    assert angle_deg(fit.normal, n) < 0.02
    assert abs(fit.d - d) < 1e-4  # m (0.1 mm at 0.3 m)
    # point scatter: 0.3 px at 0.3 m / 1400 px ~ 64 µm across the line, part of it off-plane
    assert 5e-6 < fit.rms < 1e-4
    assert fit.sigma0 == pytest.approx(fit.rms, rel=0.01)
    # exact stripes give the exact plane
    cam, n, d = sensor()
    exact = [stripe_on_board(cam, n, d, p)[0] for p in board_poses(8)]
    f0 = calibrate_laser_plane(None, cam, BOARD, poses=board_poses(8), stripes=exact)
    assert angle_deg(f0.normal, n) < 1e-6 and abs(f0.d - d) < 1e-9 and f0.rms < 1e-9


def test_covariance_matches_monte_carlo_scatter() -> None:
    _, n, d = sensor()
    poses = board_poses(8)
    fits = [_fit(100 + k, poses) for k in range(150)]
    P = np.array([f.coefficients for f in fits])
    emp = np.cov(P.T)
    pred = np.mean([f.covariance for f in fits], axis=0)
    # per coefficient: predicted std within 20 % of the scatter (150 runs: ~6 % sampling error)
    ratio = np.sqrt(np.diag(pred) / np.diag(emp))
    assert np.all((ratio > 0.8) & (ratio < 1.25)), ratio
    # normalised errors against the truth: chi² with 3 degrees of freedom (rank-3 covariance)
    truth = np.append(n, d)
    chi2 = [
        float((p - truth) @ np.linalg.pinv(f.covariance, rcond=1e-9) @ (p - truth))
        for p, f in zip(P, fits, strict=True)
    ]
    assert 2.4 < np.mean(chi2) < 3.7
    # the view-clustered covariance agrees here (no pose errors): within 35 %
    predv = np.mean([f.covariance_views for f in fits], axis=0)
    assert np.all(np.abs(np.sqrt(np.diag(predv) / np.diag(emp)) - 1) < 0.35)


def test_view_with_wrong_board_pose_is_rejected_and_reported() -> None:
    cam, n, d = sensor()
    poses = board_poses(8)
    rng = np.random.default_rng(3)
    stripes = [stripe_on_board(cam, n, d, p, sigma=SIGMA, rng=rng)[0] for p in poses]
    bad = list(poses)
    bad[2] = RigidTransform(poses[2].R, poses[2].t + poses[2].R[:, 2] * 0.002)  # board 2 mm off
    fit = calibrate_laser_plane(None, cam, BOARD, poses=bad, stripes=stripes)
    assert fit.n_views == 7
    assert not fit.views[2].used and "disagree" in (fit.views[2].reason or "")
    assert angle_deg(fit.normal, n) < 0.02 and abs(fit.d - d) < 1e-4
    assert fit.views[2].rms > 10 * max(v.rms for v in fit.views if v.used)
    loose = calibrate_laser_plane(None, cam, BOARD, poses=bad, stripes=stripes, reject=None)
    assert loose.n_views == 8 and loose.rms > 3 * fit.rms
    assert angle_deg(loose.normal, n) > 5 * angle_deg(fit.normal, n)


def test_json_round_trip() -> None:
    fit = _fit(4, board_poses(6))
    back = LaserPlaneFit.from_dict(json.loads(json.dumps(fit.to_dict())))
    np.testing.assert_allclose(back.normal, fit.normal, rtol=0, atol=1e-15)
    assert back.d == fit.d and back.unit == "m" and back.n_views == fit.n_views
    np.testing.assert_array_equal(back.covariance, fit.covariance)
    assert back.covariance_views is not None and fit.covariance_views is not None
    np.testing.assert_array_equal(back.covariance_views, fit.covariance_views)
    assert [v.to_dict() for v in back.views] == [v.to_dict() for v in fit.views]


def test_fewer_than_two_usable_views() -> None:
    cam, n, d = sensor()
    poses = board_poses(3)
    stripes = [stripe_on_board(cam, n, d, p)[0] for p in poses]
    empty = Stripe(np.empty((0, 2)), np.empty(0), np.empty(0), np.empty(0, np.int64))
    with pytest.raises(DegenerateGeometryError, match=r"1 usable view\(s\) .* at least 2"):
        calibrate_laser_plane(None, cam, BOARD, poses=poses, stripes=[stripes[0], empty, empty])


def test_collinear_points_undetermined() -> None:
    cam, n, d = sensor()
    pose = board_poses(1)[0]
    _, X = stripe_on_board(cam, n, d, pose)
    # two "views" whose points lie on the same 3D line: the plane through it is undetermined
    with pytest.raises(DegenerateGeometryError, match="lie on one line"):
        fit_laser_plane([X[::2], X[1::2]])
    with pytest.raises(DegenerateGeometryError, match="usable view"):
        fit_laser_plane([X])


def test_view_without_a_board_is_reported() -> None:
    cam, n, d = sensor()
    poses = board_poses(3)
    stripes = [stripe_on_board(cam, n, d, p)[0] for p in poses]
    blank = np.full((cam.height, cam.width), 128, np.uint8)
    fit = calibrate_laser_plane(
        None,
        cam,
        BOARD,
        poses=[poses[0], poses[1], None],
        board_images=[blank] * 3,
        stripes=stripes,
    )
    assert fit.n_views == 2 and not fit.views[2].used
    assert fit.views[2].reason == "board not found: chessboard 9x6 (inner corners) not found"
    assert angle_deg(fit.normal, n) < 1e-6
