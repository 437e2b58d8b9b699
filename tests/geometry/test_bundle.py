"""Bundle adjustment with self-calibration: Jacobian, accuracy, datum, precision, robustness,
bad input (meshwright.geometry.bundle and its helper modules)."""

from __future__ import annotations

from typing import Literal

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from meshwright.core.camera import Camera
from meshwright.core.errors import (
    DegenerateGeometryError,
    MeshwrightError,
    TooFewPointsError,
    ValidationError,
)
from meshwright.core.observations import ControlPoints, Observations
from meshwright.geometry.bundle import BundleConvergenceError, BundleResult, bundle_adjust
from meshwright.geometry.bundle_jacobian import INTRINSIC_NAMES, left_jacobian, rotvec_to_matrix
from meshwright.geometry.bundle_problem import build_problem, camera_table
from meshwright.geometry.bundle_solver import SchurSystem
from meshwright.synth import intrinsics, orbit_cameras

K1 = -0.2
NOISE = 0.5

Ring = tuple[tuple[Camera, ...], np.ndarray, np.ndarray]
SelfCal = tuple[tuple[Camera, ...], np.ndarray, Observations, list[Camera], BundleResult]
Small = tuple[tuple[Camera, ...], np.ndarray, Observations]
Outliers = tuple[Observations, np.ndarray]


def ring(n_cameras: int = 20, n_points: int = 300, *, seed: int = 0) -> Ring:
    """True cameras (k1 = -0.2) on a ring, true points, and the exact (n_cam, n_pts, 2) pixels
    (NaN outside the image)."""
    rng = np.random.default_rng(seed)
    cam = intrinsics(640, 480, dist=(K1, 0.0, 0.0, 0.0, 0.0))
    cams = orbit_cameras(cam, (0, 0, 0.25), n=n_cameras, distance=1.6, elevation_deg=30.0)
    X = rng.uniform([-0.5, -0.5, 0.0], [0.5, 0.5, 0.6], (n_points, 3))
    uv = np.stack([c.project(X) for c in cams])
    seen = np.stack([c.in_image(u) for c, u in zip(cams, uv, strict=True)])
    uv[~seen] = np.nan
    return cams, X, uv


def noisy(uv: np.ndarray, cams: tuple[Camera, ...], noise: float, seed: int) -> Observations:
    rng = np.random.default_rng(seed)
    return Observations.from_arrays(
        uv + rng.normal(0.0, noise, uv.shape), camera_names=[c.name for c in cams]
    )


def perturbed(
    cams: tuple[Camera, ...], X: np.ndarray, *, seed: int = 1
) -> tuple[list[Camera], np.ndarray]:
    """Start values: ~2 deg and ~3 cm off, focal +3 %, no distortion; points ~2 cm off."""
    rng = np.random.default_rng(seed)
    out = []
    for c in cams:
        R = Rotation.from_rotvec(rng.normal(0, np.radians(2.0) / np.sqrt(3), 3)).as_matrix() @ c.R
        C = c.center + rng.normal(0, 0.03 / np.sqrt(3), 3)
        K = c.K.copy()
        K[0, 0] *= 1.03
        K[1, 1] *= 1.03
        out.append(c.replace(R=R, t=-R @ C, K=K, dist=np.zeros(5)))
    return out, X + rng.normal(0, 0.02, X.shape)


def umeyama(src: np.ndarray, dst: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Similarity (s, R, t) minimising |s R src + t - dst|² (Umeyama 1991)."""
    ms, md = src.mean(0), dst.mean(0)
    a, b = src - ms, dst - md
    U, S, Vt = np.linalg.svd(b.T @ a / len(src))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    R = U @ D @ Vt
    s = float(np.trace(np.diag(S) @ D) / (a**2).sum(1).mean())
    return s, R, md - s * R @ ms


@pytest.fixture(scope="module")
def scene() -> Ring:
    return ring()


@pytest.fixture(scope="module")
def selfcal(scene: Ring) -> SelfCal:
    cams, X, uv = scene
    obs = noisy(uv, cams, NOISE, seed=2)
    start, X0 = perturbed(cams, X)
    res = bundle_adjust(start, X0, obs, intrinsics="shared", refine=("f", "cx", "cy", "k1"))
    return cams, X, obs, start, res


# -- derivatives ------------------------------------------------------------------------------
def test_rotation_helpers_match_scipy_and_left_jacobian_definition() -> None:
    rng = np.random.default_rng(0)
    w = np.vstack([rng.normal(0, 1.0, (20, 3)), [[0.0, 0.0, 0.0], [1e-8, -2e-8, 0.0]]])
    np.testing.assert_allclose(rotvec_to_matrix(w), Rotation.from_rotvec(w).as_matrix(), atol=1e-14)
    d = rng.normal(0, 1e-6, (len(w), 3))
    lhs = rotvec_to_matrix(w + d)
    rhs = rotvec_to_matrix(np.einsum("nij,nj->ni", left_jacobian(w), d)) @ rotvec_to_matrix(w)
    assert np.abs(lhs - rhs).max() < 1e-11


@pytest.mark.parametrize("mode", ["shared", "per_camera"])
@pytest.mark.parametrize("with_control", [False, True])
def test_analytic_jacobian_matches_central_differences(mode: str, with_control: bool) -> None:
    cams, X, uv = ring(5, 30)
    obs = noisy(uv, cams, NOISE, seed=3)
    start, X0 = perturbed(cams, X)
    start = [c.replace(dist=np.array([-0.1, 0.02, 0.001, -0.002, 0.01])) for c in start]
    k = 4 if with_control else 0
    problem = build_problem(
        R0=np.stack([c.R for c in start]),
        C0=np.stack([c.center for c in start]),
        table=camera_table(start, shared=mode == "shared"),
        X0=X0,
        cam_of_obs=obs.camera_index,
        pt_of_obs=obs.point_index,
        uv=obs.uv,
        weights=np.full(len(obs), 0.7),
        intrinsics=mode,
        refine=INTRINSIC_NAMES,
        estimated=np.ones(len(X0), bool),
        control_pts=np.arange(k),
        control_xyz=X[:k],
        control_weight=np.full((k, 3), 50.0) if k else None,
        gauge=not with_control,
        names=tuple(c.name for c in start),
    )
    rng = np.random.default_rng(4)
    x0 = problem.x0()
    big = np.abs(x0) > 10
    x = x0 + np.where(big, rng.normal(0, 1e-2, len(x0)) * np.abs(x0), rng.normal(0, 0.03, len(x0)))
    J = problem.jacobian(x).toarray()
    Jn = np.empty_like(J)
    for i in range(len(x)):
        h = 1e-6 * max(1.0, abs(x[i]))
        xp, xm = x.copy(), x.copy()
        xp[i] += h
        xm[i] -= h
        Jn[:, i] = (problem.residuals(xp) - problem.residuals(xm)) / (2 * h)
    assert np.abs(J - Jn).max() < 1e-6 * max(1.0, np.abs(J).max())
    assert not np.any((Jn != 0) & (J == 0))  # the sparsity pattern holds every derivative


def test_schur_steps_and_covariance_equal_dense_linear_algebra() -> None:
    cams, X, uv = ring(4, 25)
    obs = noisy(uv, cams, NOISE, seed=5)
    problem = build_problem(
        R0=np.stack([c.R for c in cams]),
        C0=np.stack([c.center for c in cams]),
        table=camera_table(cams, shared=True),
        X0=X,
        cam_of_obs=obs.camera_index,
        pt_of_obs=obs.point_index,
        uv=obs.uv,
        weights=np.ones(len(obs)),
        intrinsics="shared",
        refine=("f", "k1"),
        estimated=np.ones(len(X), bool),
        control_pts=np.zeros(0, np.int64),
        control_xyz=np.zeros((0, 3)),
        control_weight=None,
        gauge=True,
        names=tuple(c.name for c in cams),
    )
    J = problem.jacobian(problem.x0())
    N = (J.T @ J).toarray()
    g = np.random.default_rng(6).normal(size=N.shape[0])
    for dense_w in (True, False):
        system = SchurSystem(J, problem.n_camera_params)
        if not dense_w:  # force the sparse path
            import scipy.sparse as sp

            system.W = sp.csr_matrix(system.W)
        step = system.solve(g, 0.1)
        assert step is not None
        np.testing.assert_allclose(
            (N + 0.1 * np.diag(np.diag(N))) @ step, -g, atol=1e-8 * np.abs(g).max()
        )
        Q_cc, Q_pp = system.covariance(problem.labels)
        Q = np.linalg.inv(N)
        c = problem.n_camera_params
        np.testing.assert_allclose(Q_cc, Q[:c, :c], rtol=1e-6, atol=1e-12)
        blocks = np.stack(
            [Q[c + 3 * j : c + 3 * j + 3, c + 3 * j : c + 3 * j + 3] for j in range(25)]
        )
        np.testing.assert_allclose(Q_pp, blocks, rtol=1e-6, atol=1e-14)


# -- self-calibration -------------------------------------------------------------------------
def test_shared_self_calibration_recovers_focal_and_k1(selfcal: SelfCal) -> None:
    cams, X, obs, start, res = selfcal
    f_true = cams[0].fx
    assert abs(start[0].fx / f_true - 1) > 0.029  # started 3 % off
    for c in res.cameras:
        assert abs(c.fx / f_true - 1) < 0.02
        assert abs(c.dist[0] - K1) < 0.02 * abs(K1)
        assert c.fy == pytest.approx(c.fx)  # f moves fx and fy together
        assert c.dist[1] == 0.0  # not refined
    assert res.sigma0 == pytest.approx(NOISE, rel=0.10)
    assert res.rms == pytest.approx(NOISE * np.sqrt(2), rel=0.10)
    # far better than 2 %: within 4 predicted standard deviations
    std = res.intrinsics_std()
    assert abs(res.cameras[0].fx - f_true) < 4 * std["f"]
    assert abs(res.cameras[0].dist[0] - K1) < 4 * std["k1"]
    assert res.nfev < 30
    assert res.dof == 2 * len(obs) - res.n_unknowns
    assert res.n_unknowns == 19 * 6 - 1 + 4 + 3 * len(X)


def test_result_carries_precision_and_correlations(selfcal: SelfCal) -> None:
    _, X, obs, _, res = selfcal
    n = len(X)
    assert res.points.shape == (n, 3) and res.point_covariance.shape == (n, 3, 3)
    assert res.residuals.shape == (len(obs), 2) and res.inliers.all() and res.n_rejected == 0
    assert res.camera_rms.shape == (20,) and np.all(res.camera_rms > 0.3)
    assert res.pose_covariance.shape == (20, 6, 6)
    assert not res.pose_covariance[0].any()  # held by the gauge
    # camera 1: 5 free parameters (centre on the baseline sphere): rank 5
    assert np.linalg.matrix_rank(res.pose_covariance[1], tol=1e-16) == 5
    assert np.all(np.linalg.eigvalsh(res.pose_covariance[5]) > 0)
    assert res.intrinsics_names == ("f", "cx", "cy", "k1")
    assert res.intrinsics_covariance.shape == (1, 4, 4)
    corr = res.intrinsics_correlation()
    np.testing.assert_allclose(np.diag(corr), 1.0)
    assert -1.0 < res.correlation("f", "k1") < 1.0
    assert res.correlation("f", "k1") == pytest.approx(corr[0, 3])
    assert len(res.camera_parameter_labels) == res.camera_covariance.shape[0]
    assert "shared.f" in res.camera_parameter_labels
    i = res.camera_parameter_labels.index("shared.f")
    assert np.sqrt(res.camera_covariance[i, i]) == pytest.approx(res.intrinsics_std()["f"])
    assert np.all(res.point_std() > 0) and np.all(res.point_std() < 0.01)
    with pytest.raises(ValidationError, match="not refined"):
        res.correlation("f", "k3")
    # input cameras and the frozen result are not modified
    assert res.points.flags.writeable is False


def test_no_control_result_equals_truth_up_to_a_similarity(selfcal: SelfCal) -> None:
    cams, X, _, start, res = selfcal
    assert res.datum == "fix_first_camera_and_scale"
    # the gauge: camera 0 held at its start pose, the baseline 0-1 at its start length
    np.testing.assert_allclose(res.cameras[0].R, start[0].R, atol=1e-14)
    np.testing.assert_allclose(res.cameras[0].t, start[0].t, atol=1e-14)
    base = lambda cs: np.linalg.norm(cs[1].center - cs[0].center)  # noqa: E731
    assert base(res.cameras) == pytest.approx(base(start), rel=1e-12)
    s, R, t = umeyama(res.points, X)
    aligned = s * res.points @ R.T + t
    err = np.linalg.norm(aligned - X, axis=1)
    predicted = s * np.sqrt(np.einsum("nii->n", res.point_covariance))
    assert np.sqrt(np.mean(err**2)) < 1.5 * np.sqrt(np.mean(predicted**2))
    assert err.max() < 0.01  # metres; the start was ~2 cm off
    centres = np.stack([c.center for c in res.cameras])
    truth_c = np.stack([c.center for c in cams])
    assert np.abs(s * centres @ R.T + t - truth_c).max() < 0.01


@pytest.mark.slow
def test_covariance_agrees_with_monte_carlo() -> None:
    cams, X, uv = ring(20, 150, seed=10)
    trials = []
    predicted = None
    for k in range(60):
        obs = noisy(uv, cams, NOISE, seed=100 + k)
        res = bundle_adjust(cams, X, obs, intrinsics="shared", refine=("f", "cx", "cy", "k1"))
        trials.append(
            np.concatenate([[res.cameras[0].fx, res.cameras[0].dist[0]], res.points[:6].ravel()])
        )
        if predicted is None:
            std = res.intrinsics_std()
            predicted = np.concatenate([[std["f"], std["k1"]], res.point_std()[:6].ravel()])
    spread = np.std(np.array(trials), axis=0, ddof=1)
    assert predicted is not None
    ratio = spread / predicted
    assert np.all(ratio > 0.75) and np.all(ratio < 1.25), ratio


def test_per_camera_intrinsics() -> None:
    cams, X, uv = ring(20, 300, seed=20)
    obs = noisy(uv, cams, NOISE, seed=21)
    start, X0 = perturbed(cams, X, seed=22)
    res = bundle_adjust(start, X0, obs, intrinsics="per_camera", refine=("f", "k1"))
    f = np.array([c.fx for c in res.cameras])
    k1 = np.array([c.dist[0] for c in res.cameras])
    assert np.abs(f / cams[0].fx - 1).max() < 0.02
    assert np.abs(k1 - K1).max() < 0.1 * abs(K1)
    assert res.intrinsics_covariance.shape == (20, 2, 2)
    assert res.intrinsics_std(camera=cams[3].name)["f"] == pytest.approx(
        np.sqrt(res.intrinsics_covariance[3, 0, 0])
    )
    assert res.sigma0 == pytest.approx(NOISE, rel=0.10)
    with pytest.raises(ValidationError, match="no camera named 'nope'"):
        res.intrinsics_std(camera="nope")


def test_scipy_solver_and_finite_differences_agree_with_schur_lm() -> None:
    cams, X, uv = ring(8, 80, seed=30)
    obs = noisy(uv, cams, NOISE, seed=31)
    start, X0 = perturbed(cams, X, seed=32)
    refine = ("f", "k1")
    a = bundle_adjust(start, X0, obs, intrinsics="shared", refine=refine)
    b = bundle_adjust(start, X0, obs, intrinsics="shared", refine=refine, solver="scipy_trf")
    c = bundle_adjust(
        start,
        X0,
        obs,
        intrinsics="shared",
        refine=refine,
        solver="scipy_trf",
        jacobian="finite_difference",
    )
    for other in (b, c):
        assert other.sigma0 == pytest.approx(a.sigma0, rel=1e-6)
        np.testing.assert_allclose(other.points, a.points, atol=1e-6)
        assert other.cameras[0].fx == pytest.approx(a.cameras[0].fx, rel=1e-7)
        np.testing.assert_allclose(
            other.point_covariance, a.point_covariance, rtol=1e-3, atol=1e-14
        )


# -- datum ------------------------------------------------------------------------------------
@pytest.mark.parametrize("sigma", [None, 0.001])
def test_control_points_define_the_datum(scene: Ring, sigma: float | None) -> None:
    cams, X, uv = scene
    obs = noisy(uv, cams, NOISE, seed=40)
    start, X0 = perturbed(cams, X, seed=41)
    idx = np.arange(0, 300, 30)
    names = [obs.point_names[j] for j in idx]
    ctrl = ControlPoints(
        tuple(names), X[idx], None if sigma is None else np.full((len(idx), 3), sigma)
    )
    res = bundle_adjust(start, X0, obs, intrinsics="shared", refine=("f", "k1"), control=ctrl)
    assert res.datum == "control"
    err = res.points - X
    if sigma is None:
        np.testing.assert_array_equal(res.points[idx], X[idx])  # held
        assert not res.point_estimated[idx].any() and not res.point_covariance[idx].any()
    else:
        assert np.abs(err[idx]).max() < 4 * sigma
        assert res.n_observations == 2 * len(obs) + 3 * len(idx)
    free = res.point_estimated
    chi2 = np.einsum(
        "ni,nij,nj->n", err[free], np.linalg.inv(res.point_covariance[free]), err[free]
    )
    assert 0.6 < chi2.mean() / 3 < 1.6  # errors consistent with the predicted covariance
    assert np.abs(err).max() < 0.01  # in the control frame, no similarity removed
    assert res.cameras[0].fx == pytest.approx(cams[0].fx, rel=0.02)
    assert np.all(np.linalg.eigvalsh(res.pose_covariance[0]) > 0)  # no camera is held


# -- robustness -------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def outlier_obs(scene: Ring) -> Outliers:
    cams, _, uv = scene
    obs = noisy(uv, cams, NOISE, seed=50)
    rng = np.random.default_rng(51)
    bad = rng.random(len(obs)) < 0.05
    angle = rng.uniform(0, 2 * np.pi, len(obs))
    offset = 20.0 * np.column_stack([np.cos(angle), np.sin(angle)]) * bad[:, None]
    obs = Observations(
        obs.camera_index, obs.point_index, obs.uv + offset, obs.camera_names, obs.point_names
    )
    return obs, bad


@pytest.mark.parametrize("loss", ["huber", "soft_l1", "cauchy"])
def test_robust_loss_downweights_gross_outliers(
    scene: Ring, outlier_obs: Outliers, loss: Literal["huber", "soft_l1", "cauchy"]
) -> None:
    cams, X, _ = scene
    obs, bad = outlier_obs
    start, X0 = perturbed(cams, X, seed=52)
    res = bundle_adjust(
        start, X0, obs, intrinsics="shared", refine=("f", "cx", "cy", "k1"), loss=loss
    )
    assert res.cameras[0].fx == pytest.approx(cams[0].fx, rel=0.02)
    assert abs(res.cameras[0].dist[0] - K1) < 0.02 * abs(K1)
    v = np.linalg.norm(res.residuals, axis=1)
    assert np.median(v[bad]) > 15.0  # outliers keep their large residuals
    assert np.median(v[~bad]) < 1.5 * NOISE * np.sqrt(np.log(4))


def test_outlier_rejection_removes_gross_errors(scene: Ring, outlier_obs: Outliers) -> None:
    cams, X, _ = scene
    obs, bad = outlier_obs
    start, X0 = perturbed(cams, X, seed=53)
    res = bundle_adjust(
        start,
        X0,
        obs,
        intrinsics="shared",
        refine=("f", "cx", "cy", "k1"),
        loss="huber",
        reject_sigma=4.0,
    )
    plain = bundle_adjust(start, X0, obs, intrinsics="shared", refine=("f", "cx", "cy", "k1"))
    assert abs(plain.cameras[0].dist[0] - K1) > 0.05 * abs(K1)  # least squares is pulled off
    assert plain.sigma0 > 5 * NOISE
    assert not res.inliers[bad].any()  # every 20 px error rejected
    assert res.n_rejected < bad.sum() + 0.01 * len(obs)
    assert res.sigma0 == pytest.approx(NOISE, rel=0.10)
    assert res.cameras[0].fx == pytest.approx(cams[0].fx, rel=0.005)


# -- bad input --------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def small() -> Small:
    cams, X, uv = ring(4, 30, seed=60)
    return cams, X, noisy(uv, cams, NOISE, seed=61)


def test_fewer_observations_than_unknowns(small: Small) -> None:
    cams, X, obs = small
    uv = obs.to_dense()[:2, :5]
    few = Observations.from_arrays(uv, camera_names=[c.name for c in cams[:2]])
    with pytest.raises(TooFewPointsError, match=r"observations .* for .* unknowns"):
        bundle_adjust(cams[:2], X[:5], few, intrinsics="shared", refine=INTRINSIC_NAMES)


def test_camera_without_observations_is_named(small: Small) -> None:
    cams, X, obs = small
    extra = cams[0].replace(name="lonely")
    with pytest.raises(ValidationError, match="'lonely' has no observation"):
        bundle_adjust([*cams, extra], X, obs)
    with pytest.raises(ValidationError, match="not in `cameras`"):
        bundle_adjust(cams[:3], X, obs)


def test_nan_is_rejected(small: Small) -> None:
    cams, X, obs = small
    bad = X.copy()
    bad[3, 1] = np.nan
    with pytest.raises(ValidationError, match="`points` contains 1 non-finite"):
        bundle_adjust(cams, bad, obs)
    with pytest.raises(ValidationError, match="non-finite"):
        Observations(
            obs.camera_index,
            obs.point_index,
            np.full_like(obs.uv, np.nan),
            obs.camera_names,
            obs.point_names,
        )


def test_points_behind_a_camera_at_the_start(small: Small) -> None:
    cams, X, obs = small
    flipped = cams[2].replace(
        R=np.diag([-1.0, 1.0, -1.0]) @ cams[2].R, t=np.diag([-1.0, 1.0, -1.0]) @ cams[2].t
    )
    with pytest.raises(DegenerateGeometryError, match=rf"behind their camera .*'{cams[2].name}'"):
        bundle_adjust([cams[0], cams[1], flipped, cams[3]], X, obs)


def test_other_bad_input(small: Small) -> None:
    cams, X, obs = small
    with pytest.raises(ValidationError, match="`intrinsics`"):
        bundle_adjust(cams, X, obs, intrinsics="all")  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="`refine`"):
        bundle_adjust(cams, X, obs, intrinsics="shared", refine=("f", "k4"))
    with pytest.raises(ValidationError, match="`loss`"):
        bundle_adjust(cams, X, obs, loss="l2")  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="`points` must have shape"):
        bundle_adjust(cams, X[:10], obs)
    with pytest.raises(ValidationError, match="finite_difference"):
        bundle_adjust(cams, X, obs, jacobian="finite_difference")
    # a point seen once
    dense = obs.to_dense()
    dense[1:, 0] = np.nan
    with pytest.raises(TooFewPointsError, match="fewer than 2 images"):
        bundle_adjust(cams, X, Observations.from_arrays(dense, camera_names=[c.name for c in cams]))
    names = obs.point_names
    with pytest.raises(TooFewPointsError, match="2 control points"):
        bundle_adjust(cams, X, obs, control=ControlPoints(names[:2], X[:2]))
    line = np.array([[0, 0, 0], [0.1, 0, 0], [0.2, 0, 0]], float)
    with pytest.raises(DegenerateGeometryError, match="collinear"):
        bundle_adjust(cams, X, obs, control=ControlPoints(names[:3], line))
    start, X0 = perturbed(cams, X, seed=62)
    with pytest.raises(BundleConvergenceError, match="did not converge"):
        bundle_adjust(start, X0, obs, max_nfev=2)
    assert issubclass(BundleConvergenceError, MeshwrightError)


def test_first_two_cameras_at_one_place_give_no_scale(small: Small) -> None:
    cams, X, obs = small
    twin = cams[0].replace(name=cams[1].name)
    with pytest.raises(DegenerateGeometryError, match="baseline"):
        bundle_adjust([cams[0], twin, *cams[2:]], X, obs)


def test_singular_normal_matrix_names_the_parameter(small: Small) -> None:
    cams, X, obs = small
    problem = build_problem(
        R0=np.stack([c.R for c in cams]),
        C0=np.stack([c.center for c in cams]),
        table=camera_table(cams, shared=True),
        X0=X,
        cam_of_obs=obs.camera_index,
        pt_of_obs=obs.point_index,
        uv=obs.uv,
        weights=np.ones(len(obs)),
        intrinsics="shared",
        refine=("f", "k1", "k3"),
        estimated=np.ones(len(X), bool),
        control_pts=np.zeros(0, np.int64),
        control_xyz=np.zeros((0, 3)),
        control_weight=None,
        gauge=True,
        names=tuple(c.name for c in cams),
    )
    J = problem.jacobian(problem.x0()).tolil()
    J[:, problem.labels.index("shared.k3")] = 0.0  # a parameter no observation depends on
    with pytest.raises(DegenerateGeometryError, match=r"singular.*shared\.k3"):
        SchurSystem(J.tocsr(), problem.n_camera_params).covariance(problem.labels)
