"""``refine_cameras``: reprojection-error refinement with distortion and covariances."""

from __future__ import annotations

import numpy as np
import pytest

from meshwright.core.camera import Camera
from meshwright.core.errors import TooFewPointsError, ValidationError
from meshwright.geometry.camera_refine import distortion_names, refine_cameras
from meshwright.geometry.resection import rotation_to_rotvec
from tests.geometry.dlt_scenes import DISTORTION, scene_cameras, scene_points

Problem = tuple[list[Camera], np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def _problem(noise: float, seed: int, dist: tuple[float, ...] | None = DISTORTION) -> Problem:
    cams = scene_cameras(dist=dist)
    X = scene_points(40)
    rng = np.random.default_rng(seed)
    ci = np.repeat(np.arange(len(cams)), len(X))
    pi = np.tile(np.arange(len(X)), len(cams))
    uv = np.vstack([c.project(X) for c in cams]) + rng.normal(0, noise, (len(ci), 2))
    return cams, X, ci, pi, uv


def _perturbed(cams: list[Camera]) -> list[Camera]:
    out = []
    for c in cams:
        K = c.K.copy()
        K[0, 0] *= 1.02
        K[1, 1] *= 0.99
        K[0, 2] += 3.0
        out.append(c.replace(K=K, dist=np.zeros(5), t=c.t + 0.005))
    return out


def test_recovers_exact_cameras_from_a_perturbed_start() -> None:
    cams, X, ci, pi, uv = _problem(0.0, 0)
    res = refine_cameras(_perturbed(cams), X, ci, pi, uv, shared_intrinsics=True)
    for got, true in zip(res.cameras, cams, strict=True):
        np.testing.assert_allclose(got.K, true.K, atol=1e-6)
        np.testing.assert_allclose(got.dist[:4], true.dist[:4], atol=1e-9)
        np.testing.assert_allclose(got.center, true.center, atol=1e-9)
        assert got.name == true.name
    assert np.abs(res.residuals).max() < 1e-8
    assert res.redundancy == 2 * len(uv) - (8 + 6 * len(cams))


def test_observation_order_does_not_matter() -> None:
    cams, X, ci, pi, uv = _problem(0.5, 1)
    start = _perturbed(cams)
    a = refine_cameras(start, X, ci, pi, uv)
    perm = np.random.default_rng(0).permutation(len(ci))
    b = refine_cameras(start, X, ci[perm], pi[perm], uv[perm])
    np.testing.assert_allclose(b.residuals, a.residuals[perm], atol=1e-8)
    for ca, cb in zip(a.cameras, b.cameras, strict=True):
        np.testing.assert_allclose(cb.K, ca.K, atol=1e-7)
    # residuals are projected - observed, in the input order
    proj = np.vstack([a.cameras[c].project(X[p][None])[0] for c, p in zip(ci, pi, strict=True)])
    np.testing.assert_allclose(a.residuals, proj - uv, atol=1e-9)


@pytest.mark.slow
def test_covariance_agrees_with_monte_carlo() -> None:
    """150 noise draws (0.5 px): the predicted std of fx, cx, k1 and of the first camera's
    rotation and translation match the spread of the estimates within 20 %."""
    cams, X, ci, pi, clean = _problem(0.0, 0)
    rng = np.random.default_rng(42)
    names = ("fx", "cx", "k1", "rx", "tz")
    est, pred = [], []
    for _ in range(150):
        uv = clean + rng.normal(0, 0.5, clean.shape)
        res = refine_cameras(cams, X, ci, pi, uv, shared_intrinsics=True)
        c = res.cameras[0]
        values = dict(zip(("rx", "ry", "rz"), rotation_to_rotvec(c.R), strict=True))
        values.update(fx=c.fx, cx=c.cx, k1=c.dist[0], tz=c.t[2])
        est.append([values[n] for n in names])
        sd = res.std(0)
        pred.append([sd[n] for n in names])
    ratio = np.std(est, axis=0, ddof=1) / np.mean(pred, axis=0)
    assert np.all(np.abs(ratio - 1) < 0.2), dict(zip(names, ratio.round(3), strict=True))


def test_distortion_names() -> None:
    assert distortion_names(True) == ("k1", "k2", "p1", "p2")
    assert distortion_names(False) == ()
    assert distortion_names(("k3", "k1")) == ("k1", "k3")
    assert distortion_names("k1") == ("k1",)
    with pytest.raises(ValidationError, match="distortion"):
        distortion_names(("k1", "k1"))


def test_bad_input() -> None:
    cams, X, ci, pi, uv = _problem(0.0, 0)
    with pytest.raises(ValidationError, match="out of range"):
        refine_cameras(cams[:2], X, ci, pi, uv)
    with pytest.raises(ValidationError, match="sigma"):
        refine_cameras(cams, X, ci, pi, uv, sigma=np.zeros(len(ci)))
    with pytest.raises(ValidationError, match="Camera"):
        refine_cameras([None], X, ci, pi, uv)  # type: ignore[list-item]
    bad = uv.copy()
    bad[3, 0] = np.nan
    with pytest.raises(ValidationError, match="non-finite"):
        refine_cameras(cams, X, ci, pi, bad)
    with pytest.raises(TooFewPointsError, match="observation equations"):
        refine_cameras(cams, X, ci[:10], pi[:10], uv[:10])
