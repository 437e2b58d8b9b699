"""Forward ray intersection (seed 000): exactness, precision against Monte-Carlo, the seed's
literal equations on CollinearityCamera, flags and errors, real Middlebury cameras, the CLI."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from meshwright.core import Camera, CollinearityCamera, MeshwrightError, RigidTransform
from meshwright.core.errors import (
    DegenerateGeometryError,
    FormatError,
    TooFewPointsError,
    ValidationError,
)
from meshwright.core.observations import Observations
from meshwright.geometry import intersection, intersection_kernel
from meshwright.geometry.intersection import (
    IntersectionFlag,
    intersect,
    intersect_dense,
    triangulate_linear,
)
from meshwright.synth import intrinsics, look_at, orbit_cameras

STRONG = (-0.35, 0.15, 0.002, -0.001, 0.0)


def ring(n: int, *, dist: Sequence[float] | None = None, distance: float = 3.0) -> list[Camera]:
    cam = intrinsics(1280, 960, hfov_deg=70, dist=dist)
    return list(
        orbit_cameras(cam, (0, 0, 0), n=n, distance=distance, elevation_deg=30, sweep_deg=120)
    )


def project_all(cams: Sequence[Camera], X: np.ndarray) -> np.ndarray:
    return np.stack([c.project(X) for c in cams])


@pytest.fixture
def small_chunks(monkeypatch: pytest.MonkeyPatch) -> None:
    """Many chunks (and so the thread pool) on small inputs."""
    monkeypatch.setattr(intersection_kernel, "RAYS_PER_CHUNK", 64)


# ----------------------------------------------------------------------------- exactness


@pytest.mark.parametrize("table", [True, False])
def test_exact_without_noise_mixed_visibility(
    small_chunks: None, monkeypatch: pytest.MonkeyPatch, table: bool
) -> None:
    if not table:  # the path for camera x point tables too large to hold
        monkeypatch.setattr(intersection, "_use_table", lambda n_cams, n_points, m: False)
    rng = np.random.default_rng(0)
    cams = ring(5)
    X = rng.uniform(-0.5, 0.5, (600, 3))
    uv = project_all(cams, X)
    seen = rng.random(uv.shape[:2]) < 0.6
    seen[:2, :] = True  # every point in >= 2 views; patterns of 2..5 views, some rare
    uv[~seen] = np.nan
    res = intersect_dense(cams, uv, workers=2)
    assert np.abs(res.points - X).max() < 1e-9
    assert np.all(res.flags == 0) and res.good.all()
    assert np.array_equal(res.rays, seen.sum(axis=0))
    assert np.nanmax(np.abs(res.residuals)) < 1e-6
    assert res.residuals.shape == (int(seen.sum()), 2)
    assert np.nanmax(res.sigma0) < 1e-6
    assert res.iterations.max() <= 3


def test_observations_order_and_dense_agree(small_chunks: None) -> None:
    rng = np.random.default_rng(1)
    cams = [c.replace(name=f"view{i}") for i, c in enumerate(ring(4))]
    X = rng.uniform(-0.5, 0.5, (300, 3))
    uv = project_all(cams, X) + rng.normal(0, 0.3, (4, 300, 2))
    uv[rng.random((4, 300)) < 0.3] = np.nan
    uv[:2] = project_all(cams[:2], X) + rng.normal(0, 0.3, (2, 300, 2))
    dense = intersect_dense(cams, uv, sigma_px=0.3)
    obs = Observations.from_arrays(uv, camera_names=[c.name for c in cams])
    perm = rng.permutation(len(obs))  # observations in any order, cameras listed reversed
    shuffled = Observations(
        obs.camera_index[perm],
        obs.point_index[perm],
        obs.uv[perm],
        obs.camera_names,
        obs.point_names,
    )
    res = intersect(cams[::-1], shuffled, sigma_px=0.3)
    np.testing.assert_allclose(res.points, dense.points, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res.covariance, dense.covariance, rtol=1e-9, atol=1e-20)
    np.testing.assert_allclose(res.residuals, dense.residuals[perm], rtol=0, atol=1e-9)
    np.testing.assert_allclose(res.sigma0, dense.sigma0, rtol=1e-9)


def test_rigid_motion_moves_points_and_covariances() -> None:
    rng = np.random.default_rng(2)
    cams = ring(3)
    X = rng.uniform(-0.5, 0.5, (50, 3))
    uv = project_all(cams, X) + rng.normal(0, 0.5, (3, 50, 2))
    base = intersect_dense(cams, uv)
    T = RigidTransform.from_rotvec(rng.normal(size=3), rng.normal(size=3))
    moved = [c.replace(R=c.R @ T.R.T, t=c.t - c.R @ T.R.T @ T.t) for c in cams]
    res = intersect_dense(moved, uv)
    np.testing.assert_allclose(res.points, T.apply(base.points), atol=1e-9)
    rotated = np.einsum("ij,njk,lk->nil", T.R, base.covariance, T.R)
    np.testing.assert_allclose(res.covariance, rotated, rtol=1e-6, atol=1e-15)
    np.testing.assert_allclose(res.sigma0, base.sigma0, rtol=1e-6)


def test_triangulate_linear() -> None:
    rng = np.random.default_rng(3)
    cams = ring(3)
    X = rng.uniform(-0.5, 0.5, (100, 3))
    uv = project_all(cams, X)
    uv[1:, :5] = np.nan  # seen once only
    Xl = triangulate_linear([c.P for c in cams], uv)
    assert np.isnan(Xl[:5]).all()
    np.testing.assert_allclose(Xl[5:], X[5:], atol=1e-9)


# ----------------------------------------------------------------------------- precision


def monte_carlo(
    cams: Sequence[Camera], X: np.ndarray, trials: int, sigma: float, model: str, seed: int
) -> tuple[np.ndarray, np.ndarray, intersection.IntersectionResult]:
    """All trials in one call: (trials x n) points; returns errors (trials, n, 3), the mean
    predicted a-priori covariance (n, 3, 3) and the result."""
    rng = np.random.default_rng(seed)
    n = len(X)
    uv = np.tile(project_all(cams, X), (1, trials, 1))
    uv += rng.normal(0.0, sigma, uv.shape)
    res = intersect_dense(cams, uv, sigma_px=sigma, model=model)  # type: ignore[arg-type]
    err = (res.points - np.tile(X, (trials, 1))).reshape(trials, n, 3)
    assert res.covariance_apriori is not None
    return err, res.covariance_apriori.reshape(trials, n, 3, 3).mean(axis=0), res


@pytest.mark.parametrize("n_views", [2, 4])
def test_predicted_sigma_matches_monte_carlo(n_views: int) -> None:
    """1000 trials x 20 points: sqrt(diag(sigma_px² (A'A)^-1)) within 10 % of the spread."""
    rng = np.random.default_rng(4)
    X = rng.uniform(-0.5, 0.5, (20, 3))
    sigma = 0.5
    err, cov, res = monte_carlo(ring(n_views), X, 1000, sigma, "exact", seed=5)
    predicted = np.sqrt(np.einsum("nii->ni", cov))
    ratio = err.std(axis=0) / predicted
    assert np.all(np.abs(ratio - 1) < 0.10), ratio
    # the full 3x3 shape: mean Mahalanobis distance e' Q^-1 e is 3 (chi² with 3 dof)
    maha = np.einsum("tni,nij,tnj->tn", err, np.linalg.inv(cov), err)
    assert abs(maha.mean() / 3 - 1) < 0.03
    # sigma0 estimates the injected noise: E[sigma0²] = sigma² (2k - 3 dof per point)
    assert abs(np.mean(res.sigma0**2) / sigma**2 - 1) < 0.05
    # the a-posteriori covariance sigma0² (A'A)^-1 equals the a-priori one on average
    post = np.einsum("nii->ni", res.covariance.reshape(1000, 20, 3, 3).mean(axis=0))
    assert abs(np.mean(post / np.einsum("nii->ni", cov)) - 1) < 0.05


def test_strong_distortion_exact_and_precise() -> None:
    """k1 = -0.35: exact without noise (both models); with noise the exact model's predicted
    sigma matches Monte-Carlo, the seed's (distortion derivatives omitted) is optimistic."""
    rng = np.random.default_rng(6)
    cams = ring(4, dist=STRONG, distance=2.0)
    X = rng.uniform(-1.0, 1.0, (20, 3))  # reaches the image corners, where distortion is strong
    uv = project_all(cams, X)
    assert np.isfinite(uv).all()
    for model in ("exact", "linearised"):
        res = intersect_dense(cams, uv, model=model)  # type: ignore[arg-type]
        assert np.abs(res.points - X).max() < 1e-9, model
        assert np.nanmax(np.abs(res.residuals)) < 1e-6
    ratios = {}
    for model in ("exact", "linearised"):
        err, cov, res = monte_carlo(cams, X, 1000, 0.5, model, seed=7)
        ratios[model] = err.std(axis=0) / np.sqrt(np.einsum("nii->ni", cov))
        assert abs(np.mean(res.sigma0**2) / 0.25 - 1) < 0.05
    assert np.all(np.abs(ratios["exact"] - 1) < 0.10), ratios["exact"]
    assert ratios["linearised"].max() > 1.2  # measured 1.38: the seed's Q ignores the distortion


# ----------------------------------------------------------------------------- the seed


def seed_literal(
    ccs: Sequence[CollinearityCamera], xy: np.ndarray, X: np.ndarray, tol: float = 1e-12
) -> tuple[np.ndarray, float, np.ndarray, np.ndarray]:
    """Seed 000 "Forward ray intersection 2-5", one point, written out as in the seed:
    returns X, sigma0, Q and v (2n,) of the last iteration."""
    for _ in range(20):
        A, l = [], []
        for cc, (xo, yo) in zip(ccs, xy, strict=True):
            r = cc.rotation  # r[i-1, j-1] = r_ij
            c = cc.principal_distance
            d = X - cc.projection_centre
            Zx = r[0, 0] * d[0] + r[1, 0] * d[1] + r[2, 0] * d[2]
            Zy = r[0, 1] * d[0] + r[1, 1] * d[1] + r[2, 1] * d[2]
            N = r[0, 2] * d[0] + r[1, 2] * d[1] + r[2, 2] * d[2]
            A.append([-c / N**2 * (N * r[i, 0] - Zx * r[i, 2]) for i in range(3)])
            A.append([-c / N**2 * (N * r[i, 1] - Zy * r[i, 2]) for i in range(3)])
            x_hat, y_hat = cc.project(X[None])[0]  # equation (*), with dx', dy'
            l += [xo - x_hat, yo - y_hat]
        Am, lv = np.array(A), np.array(l)
        Ninv = np.linalg.inv(Am.T @ Am)
        x = Ninv @ Am.T @ lv
        v = Am @ x - lv
        s0sq = v @ v / (2 * len(ccs) - 3)
        X = X + x
        if np.abs(x).max() < tol:
            break
    return X, float(np.sqrt(s0sq)), s0sq * Ninv, v


@pytest.mark.parametrize(("dist", "model"), [(None, "exact"), (STRONG, "linearised")])
def test_equals_the_seed_equations_on_collinearity_cameras(
    dist: Sequence[float] | None, model: str
) -> None:
    rng = np.random.default_rng(8)
    cams = ring(4, dist=dist, distance=2.0)
    X = rng.uniform(-0.8, 0.8, (5, 3))
    uv = project_all(cams, X) + rng.normal(0, 0.7, (4, 5, 2))
    res = intersect_dense(cams, uv, model=model)  # type: ignore[arg-type]
    sx = 0.0055  # mm per pixel: image coordinates x', y' in mm, c = fx * sx
    ccs = [c.to_collinearity(sx) for c in cams]
    start = triangulate_linear(
        [c.P for c in cams],
        np.stack([c.undistort_points(p) for c, p in zip(cams, uv, strict=True)]),
    )
    for j in range(5):
        xy = np.stack([cc.pixels_to_image(uv[i, j][None])[0] for i, cc in enumerate(ccs)])
        Xs, s0, Q, v = seed_literal(ccs, xy, start[j])
        np.testing.assert_allclose(res.points[j], Xs, rtol=0, atol=1e-9)
        assert res.sigma0[j] * sx == pytest.approx(s0, rel=1e-6)  # sigma0: px here, mm there
        np.testing.assert_allclose(res.covariance[j], Q, rtol=1e-6, atol=1e-18)
        # v = A x - l: computed minus observed, image axes (x' right, y' up) in mm
        rows = res.residuals.reshape(4, 5, 2)[:, j] * [sx, -sx]
        np.testing.assert_allclose(rows.ravel(), v, rtol=0, atol=1e-9)


# ----------------------------------------------------------------------------- flags, errors


def two_views_and_one() -> tuple[list[Camera], np.ndarray, np.ndarray]:
    cams = ring(3)
    X = np.array([[0.1, 0.0, 0.2], [0.0, 0.1, -0.1], [0.2, 0.2, 0.0]])
    return cams, X, project_all(cams, X)


def test_flags_one_ray_tiny_angle_and_behind() -> None:
    cams, _, uv = two_views_and_one()
    uv[1:, 0] = np.nan  # point 0: one ray
    res = intersect_dense(cams, uv)
    assert res.flags[0] == IntersectionFlag.TOO_FEW_RAYS and np.isnan(res.points[0]).all()
    assert np.isnan(res.covariance[0]).all() and np.isnan(res.sigma0[0]) and res.rays[0] == 1
    assert np.isnan(res.residuals[0]).all()  # the observation of point 0 (camera 0)
    assert list(res.good) == [False, True, True]
    assert res.flag_counts()["TOO_FEW_RAYS"] == 1

    base = intrinsics(640, 480)
    near = [look_at(base, (x, -3.0, 0.0), (0, 0, 0)) for x in (0.0, 0.001, 2.0)]
    Y = np.array([[0.0, 0.0, 0.0], [0.1, 0.1, 0.1], [0.1, -0.1, 0.0]])
    uv2 = project_all(near, Y)
    uv2[2, :2] = np.nan  # points 0, 1: two rays 1 mm apart at 3 m (0.02 deg); point 2: good
    res2 = intersect_dense(near, uv2)
    assert res2.flags.tolist() == [IntersectionFlag.SMALL_ANGLE] * 2 + [0]
    assert np.all(res2.angle_deg[:2] < 0.05) and res2.angle_deg[2] > 30
    ok = intersect_dense(near, uv2, min_angle_deg=0.01)
    assert ok.good.all() and np.abs(ok.points - Y).max() < 1e-6
    with pytest.raises(TooFewPointsError, match="SMALL_ANGLE: 2"):
        intersect_dense(near[:2], uv2[:2, :2])
    # two cameras at the same place: parallel rays, singular normal equations, no point
    same = [*near, near[0].replace(name="copy")]
    uv3 = np.concatenate([uv2, uv2[:1]])
    uv3[1:3, 0] = np.nan  # point 0 seen by camera 0 and its copy only
    res3 = intersect_dense(same, uv3)
    assert res3.flags[0] == (
        IntersectionFlag.SINGULAR | IntersectionFlag.SMALL_ANGLE | IntersectionFlag.NO_BASELINE
    )
    assert np.isnan(res3.points[0]).all() and res3.angle_deg[0] == 0.0
    assert res3.good[2] and not res3.good[0]


def test_cameras_sharing_one_centre_give_no_good_point() -> None:
    """Observations made with a baseline, cameras that (wrongly) share one centre: every ray
    passes through that centre, so the solver's only intersection is the centre itself."""
    rng = np.random.default_rng(3)
    X = rng.uniform(-0.5, 0.5, (20, 3))
    true = [
        look_at(intrinsics(name=f"c{i}"), (x, -3.0, 0.0), (0, 0, 0)) for i, x in enumerate((-1, 1))
    ]
    uv = project_all(true, X)
    same = [c.replace(t=-c.R @ np.array([0.0, -3.0, 0.0])) for c in true]
    with pytest.raises(DegenerateGeometryError, match="the cameras share one projection centre"):
        intersect_dense(same, uv)
    with pytest.raises(DegenerateGeometryError, match="no baseline"):
        intersect(same, Observations.from_arrays(uv, camera_names=["c0", "c1"]))
    # a rotating pair at one centre plus a camera elsewhere (observations consistent with
    # them): points seen by the pair alone are NO_BASELINE, the others are good
    pair = [
        look_at(intrinsics(name=f"p{i}"), (0.0, -3.0, 0.0), (x, 0, 0))
        for i, x in enumerate((-0.2, 0.2))
    ]
    third = look_at(intrinsics(name="q"), (1.5, -2.5, 1.0), (0, 0, 0))
    uv3 = project_all([*pair, third], X) + rng.normal(0, 0.2, (3, 20, 2))
    uv3[2, :5] = np.nan
    res = intersect_dense([*pair, third], uv3)
    assert res.good[5:].all() and not res.good[:5].any()
    assert np.all(res.flags[:5] & IntersectionFlag.NO_BASELINE)
    assert not np.any(res.flags[5:] & IntersectionFlag.NO_BASELINE)
    assert res.flag_counts()["NO_BASELINE"] == 5
    # two rotating pairs at two centres, each point seen by one pair only: the error names it
    other = [
        look_at(intrinsics(name=f"o{i}"), (2.0, -2.0, 0.0), (0, x, 0))
        for i, x in enumerate((-0.2, 0.2))
    ]
    uv4 = project_all([*pair, *other], X)
    uv4[:2, 10:] = np.nan
    uv4[2:, :10] = np.nan
    with pytest.raises(
        DegenerateGeometryError,
        match="the cameras that see each of the 20 points share one projection centre: no baseline",
    ):
        intersect_dense([*pair, *other], uv4)


def test_point_behind_a_camera_is_flagged() -> None:
    base = intrinsics(640, 480)
    cams = [look_at(base, (x, -3.0, 0.0), (0, 0, 0)) for x in (-1.0, 1.0)]
    cams.append(look_at(base, (0.0, 3.0, 0.5), (0, 6.0, 0.5)))  # looks away from the points
    X = np.array([[0.0, 0.0, 0.0], [0.2, 0.1, 0.0]])
    uv = project_all(cams, X)
    pc = cams[2].world_to_camera(X[:1])  # z < 0: project point 0's mirrored ray by hand
    uv[2, 0] = (pc[:, :2] / pc[:, 2:]) @ cams[2].K[:2, :2].T + cams[2].K[:2, 2]
    res = intersect_dense(cams, uv)
    assert res.flags.tolist() == [IntersectionFlag.BEHIND_CAMERA, 0]
    assert res.rays.tolist() == [3, 2]
    np.testing.assert_allclose(res.points, X, atol=1e-9)


def test_observation_that_cannot_be_undistorted_is_dropped() -> None:
    cams = ring(3, dist=(-0.6, 0.0, 0.0, 0.0, 0.0))
    X = np.array([[0.0, 0.0, 0.0], [0.1, 0.1, 0.1]])
    uv = project_all(cams, X)
    uv[2, 1] = (1e6, 1e6)  # far outside the region where the distortion is invertible
    res = intersect_dense(cams, uv)
    assert res.flags[1] == IntersectionFlag.BAD_OBSERVATION and res.good[1]
    assert res.rays.tolist() == [3, 2]
    assert np.isnan(res.residuals[-1]).all()
    np.testing.assert_allclose(res.points, X, atol=1e-9)


def test_errors_name_what_is_wrong() -> None:
    cams, _, uv = two_views_and_one()
    obs = Observations.from_arrays(uv, camera_names=["a", "b", "c"])
    named = [c.replace(name=n) for c, n in zip(cams, ["a", "b", "z"], strict=True)]
    with pytest.raises(ValidationError, match=r"missing from `cameras`: \['c'\]"):
        intersect(named, obs)
    with pytest.raises(ValidationError, match="twice"):
        intersect([named[0], named[0]], obs)
    with pytest.raises(ValidationError, match="min_rays"):
        intersect_dense(cams, uv, min_rays=1)
    with pytest.raises(ValidationError, match="tol"):
        intersect_dense(cams, uv, tol=0.0)
    with pytest.raises(ValidationError, match="model"):
        intersect_dense(cams, uv, model="best")  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="uv"):
        intersect_dense(cams, uv[:2])
    with pytest.raises(TooFewPointsError, match="no finite observation"):
        intersect_dense(cams, np.full_like(uv, np.nan))
    with pytest.raises(TooFewPointsError, match="NOT_CONVERGED: 3"):
        intersect_dense(cams, uv + 0.5, max_iter=1)
    lonely = uv.copy()
    lonely[1:] = np.nan
    with pytest.raises(TooFewPointsError, match="TOO_FEW_RAYS: 3"):
        intersect_dense(cams, lonely)


def test_per_observation_sigma_weights() -> None:
    """Observations.sigma weights the rows: sigma0 is dimensionless (about 1)."""
    rng = np.random.default_rng(9)
    cams = [c.replace(name=f"c{i}") for i, c in enumerate(ring(3))]
    X = rng.uniform(-0.5, 0.5, (4000, 3))
    sig = np.array([0.2, 0.5, 1.0])
    uv = project_all(cams, X) + rng.normal(0, 1, (3, 4000, 2)) * sig[:, None, None]
    obs = Observations.from_arrays(uv, camera_names=[c.name for c in cams])
    weighted = Observations(
        obs.camera_index,
        obs.point_index,
        obs.uv,
        obs.camera_names,
        obs.point_names,
        sig[obs.camera_index],
    )
    res = intersect(cams, weighted)
    assert res.sigma_apriori == 1.0 and res.covariance_apriori is not None
    assert abs(np.mean(res.sigma0**2) - 1) < 0.05
    plain = intersect(cams, obs)
    assert plain.covariance_apriori is None
    # weighting by the true sigmas beats equal weights
    assert np.mean((res.points - X) ** 2) < 0.8 * np.mean((plain.points - X) ** 2)


# ----------------------------------------------------------------------------- real cameras


def test_middlebury_temple_features_triangulate(data_dir: Path) -> None:
    """SIFT matches between three neighbouring temple views (ratio test, epipolar check with
    the known cameras) intersect with sub-pixel RMS inside the README's bounding box."""
    import cv2

    from meshwright.io.middlebury import read_middlebury_par

    folder = data_dir / "multiview" / "temple_sparse_ring"
    cams = [read_middlebury_par(folder / "templeSR_par.txt")[i] for i in (6, 7, 8)]
    sift = cv2.SIFT_create(nfeatures=2000)
    features = []
    for cam in cams:
        image = cv2.imread(str(folder / cam.name), cv2.IMREAD_GRAYSCALE)
        kp, des = sift.detectAndCompute(image, None)
        features.append((np.array([k.pt for k in kp]), des))

    def epipolar_px(a: int, b: int, pa: np.ndarray, pb: np.ndarray) -> np.ndarray:
        R = cams[b].R @ cams[a].R.T
        t = cams[b].t - R @ cams[a].t
        tx = np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]])
        F = np.linalg.inv(cams[b].K).T @ tx @ R @ np.linalg.inv(cams[a].K)
        lines = np.c_[pa, np.ones(len(pa))] @ F.T
        return np.abs(np.sum(lines * np.c_[pb, np.ones(len(pb))], axis=1)) / np.hypot(
            lines[:, 0], lines[:, 1]
        )

    def match(a: int, b: int) -> dict[int, int]:
        pairs = cv2.BFMatcher(cv2.NORM_L2).knnMatch(features[a][1], features[b][1], k=2)
        good = np.array(
            [(m.queryIdx, m.trainIdx) for m, m2 in pairs if m.distance < 0.75 * m2.distance]
        )
        d = epipolar_px(a, b, features[a][0][good[:, 0]], features[b][0][good[:, 1]])
        return {int(i): int(j) for (i, j), e in zip(good, d, strict=True) if e < 2.0}

    m01, m12 = match(0, 1), match(1, 2)
    tracks = np.array([(i, j, m12[j]) for i, j in m01.items() if j in m12])
    uv = np.stack([features[v][0][tracks[:, v]] for v in range(3)])
    keep = epipolar_px(0, 2, uv[0], uv[2]) < 2.0
    uv = uv[:, keep]
    assert uv.shape[1] >= 20
    obs = Observations.from_arrays(uv, camera_names=[c.name for c in cams])
    res = intersect(cams, obs, sigma_px=0.5)
    assert res.good.all()
    assert res.rms < 1.0
    lo, hi = np.array([-0.073568, 0.021728, -0.012445]), np.array([0.028855, 0.181892, 0.062736])
    assert np.all((res.points >= lo) & (res.points <= hi))
    assert np.all(res.sigma_xyz < 1e-3)  # sub-millimetre at 0.6 m with 1520 px focal length


# ----------------------------------------------------------------------------- CLI


def cli_inputs(tmp_path: Path) -> tuple[Path, Path, list[Camera], Observations]:
    from meshwright.io.cameras import write_cameras
    from meshwright.io.observations import write_observations

    rng = np.random.default_rng(10)
    cams = [c.replace(name=f"img{i}.png") for i, c in enumerate(ring(3, dist=STRONG))]
    X = rng.uniform(-0.5, 0.5, (40, 3))
    uv = project_all(cams, X) + rng.normal(0, 0.4, (3, 40, 2))
    uv[2, :3] = np.nan
    uv[1, 0] = np.nan  # point 0: one ray, left out of the PLY
    obs = Observations.from_arrays(uv, camera_names=[c.name for c in cams])
    write_cameras(cams, tmp_path / "cams.json", unit="m")
    write_observations(obs, tmp_path / "obs.csv")
    return tmp_path / "cams.json", tmp_path / "obs.csv", cams, obs


def test_cli_triangulate_writes_ply_with_covariance(tmp_path: Path) -> None:
    from meshwright.cli.triangulate import register
    from meshwright.io import load
    from meshwright.io.observations import read_observations

    cams_path, obs_path, cams, _ = cli_inputs(tmp_path)
    app = typer.Typer()
    register(app)
    out = tmp_path / "run" / "points.ply"
    out.parent.mkdir()
    args = ["--cameras", str(cams_path), "--observations", str(obs_path), "--out", str(out)]
    result = CliRunner().invoke(app, [*args, "--sigma-px", "0.4", "--min-angle", "2"])
    assert result.exit_code == 0, result.output
    assert "RMS reprojection error" in result.output and "TOO_FEW_RAYS 1" in result.output
    expected = intersect(cams, read_observations(obs_path), sigma_px=0.4, min_angle_deg=2.0)
    cloud = load(out)
    assert cloud.unit == "m" and len(cloud) == 39
    solved = cloud.attributes["point_index"]
    assert solved.tolist() == list(range(1, 40))
    np.testing.assert_array_equal(cloud.points, expected.points[solved])
    np.testing.assert_array_equal(cloud.attributes["covariance"], expected.covariance[solved])
    np.testing.assert_array_equal(cloud.attributes["sigma0"], expected.sigma0[solved])
    np.testing.assert_array_equal(cloud.attributes["flags"], expected.flags[solved])
    assert "covariance_apriori_8" in cloud.attributes
    metrics = json.loads(out.with_name("points.metrics.json").read_text())["triangulate"]
    assert metrics["solved"] == 39 and metrics["flags"]["TOO_FEW_RAYS"] == 1
    assert metrics["flags"]["NO_BASELINE"] == 0 and metrics["unit"] == "m"
    assert metrics["rms"]["unit"] == "px"
    assert metrics["rms"]["value"] == pytest.approx(expected.rms)


def test_cli_triangulate_names_missing_cameras(tmp_path: Path) -> None:
    from meshwright.cli.triangulate import register
    from meshwright.io.cameras import write_cameras

    cams_path, obs_path, cams, _ = cli_inputs(tmp_path)
    write_cameras(cams[:2], cams_path)
    app = typer.Typer()
    register(app)
    out = tmp_path / "points.ply"
    result = CliRunner().invoke(
        app, ["--cameras", str(cams_path), "--observations", str(obs_path), "--out", str(out)]
    )
    assert isinstance(result.exception, FormatError | MeshwrightError)
    assert "img2.png" in str(result.exception) and not out.exists()
    help_text = CliRunner().invoke(app, ["--help"]).output
    assert "pixels" in help_text and "degrees" in help_text


def test_cli_triangulate_refuses_cameras_sharing_one_centre(tmp_path: Path) -> None:
    from meshwright.cli.triangulate import register
    from meshwright.io.cameras import write_cameras

    cams_path, obs_path, cams, _ = cli_inputs(tmp_path)
    centre = cams[0].center
    write_cameras([c.replace(t=-c.R @ centre) for c in cams], cams_path, unit="m")
    app = typer.Typer()
    register(app)
    out = tmp_path / "points.ply"
    result = CliRunner().invoke(
        app, ["--cameras", str(cams_path), "--observations", str(obs_path), "--out", str(out)]
    )
    assert isinstance(result.exception, DegenerateGeometryError)
    assert "the cameras share one projection centre: no baseline" in str(result.exception)
    assert not out.exists() and not out.with_name("points.metrics.json").exists()
