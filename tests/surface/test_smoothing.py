"""Smoothing: noise RMS against the true sphere falls, Taubin keeps the volume, tolerance holds."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from hypothesis import given
from hypothesis import strategies as st

from meshwright.core.errors import DegenerateGeometryError, ValidationError
from meshwright.core.mesh import Mesh
from meshwright.surface.smoothing import smooth_mesh, smoothing_weights


def noisy_sphere(seed: int = 2, sigma_edges: float = 0.2) -> tuple[Mesh, float]:
    rng = np.random.default_rng(seed)
    s = trimesh.creation.icosphere(subdivisions=4)
    v0, f = np.asarray(s.vertices), np.asarray(s.faces)
    edge = float(np.linalg.norm(v0[f[:, 0]] - v0[f[:, 1]], axis=1).mean())
    colors = rng.integers(0, 256, (len(v0), 3), dtype=np.uint8)
    v = v0 + rng.normal(0, sigma_edges * edge, v0.shape)
    return Mesh(v, f, vertex_colors=colors, vertex_normals=v0), edge


def radial_rms(vertices: np.ndarray) -> float:
    return float(np.sqrt(np.mean((np.linalg.norm(vertices, axis=1) - 1.0) ** 2)))


@pytest.mark.parametrize(
    ("method", "weights", "limit"),
    [  # measured: 0.0055, 0.0064, 0.0147, 0.0126 from 0.0152
        ("taubin", "uniform", 0.0065),
        ("taubin", "cotangent", 0.0075),
        ("laplacian", "uniform", 0.0155),
        ("laplacian", "cotangent", 0.0135),
    ],
)
def test_noise_falls_against_the_true_sphere(method: str, weights: str, limit: float) -> None:
    mesh, _ = noisy_sphere()
    before = radial_rms(mesh.vertices)
    out, report = smooth_mesh(mesh, method=method, weights=weights, iterations=10)  # type: ignore[arg-type]
    after = radial_rms(out.vertices)
    assert after < before and after < limit
    np.testing.assert_array_equal(out.faces, mesh.faces)
    np.testing.assert_array_equal(out.vertex_colors, mesh.vertex_colors)
    assert report.method == method and report.iterations == 10 and report.n_clamped == 0
    np.testing.assert_allclose(
        report.displacement, np.linalg.norm(out.vertices - mesh.vertices, axis=1)
    )
    mean_radius = float(np.linalg.norm(out.vertices, axis=1).mean())
    if method == "taubin":
        assert abs(mean_radius - 1.0) < 0.002  # no shrinkage
    else:
        assert mean_radius < 0.99  # Laplacian shrinks


def test_taubin_matches_open3d() -> None:
    mesh, _ = noisy_sphere(seed=5)
    ours, _ = smooth_mesh(mesh, method="taubin", iterations=10)
    theirs = mesh.to_open3d().filter_smooth_taubin(number_of_iterations=10)
    theirs_rms = radial_rms(np.asarray(theirs.vertices))
    # Open3D measured 0.0059 vs ours 0.0055 on seed 2 (its update differs in detail)
    assert radial_rms(ours.vertices) <= theirs_rms * 1.05


def test_tolerance_is_never_exceeded() -> None:
    mesh, edge = noisy_sphere()
    tol = 0.2 * edge
    out, report = smooth_mesh(mesh, iterations=20, max_deviation=tol)
    moved = np.linalg.norm(out.vertices - mesh.vertices, axis=1)
    assert moved.max() <= tol * (1 + 1e-12)
    assert report.n_clamped > 0 and report.max_deviation == tol
    assert radial_rms(out.vertices) < radial_rms(mesh.vertices)
    summary = report.to_dict()
    assert summary["max_displacement"] <= tol * (1 + 1e-12)


SMALL_SPHERE = trimesh.creation.icosphere(subdivisions=2)


@pytest.mark.slow  # 1000 hypothesis cases in CI: about 5-11 s
@given(
    st.integers(0, 2**32 - 1),
    st.floats(1e-4, 0.2),
    st.sampled_from(["taubin", "laplacian"]),
    st.integers(1, 6),
)
def test_tolerance_holds_for_any_noise_and_rotation(
    seed: int, tol: float, method: str, iterations: int
) -> None:
    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    v = (np.asarray(SMALL_SPHERE.vertices) + rng.normal(0, 0.05, (162, 3))) @ q.T
    mesh = Mesh(v, np.asarray(SMALL_SPHERE.faces))
    out, report = smooth_mesh(mesh, method=method, iterations=iterations, max_deviation=tol)  # type: ignore[arg-type]
    moved = np.linalg.norm(out.vertices - mesh.vertices, axis=1)
    assert moved.max() <= tol * (1 + 1e-9)
    # smoothing commutes with rotation: rotating back gives the smoothing of the unrotated mesh
    ref, _ = smooth_mesh(
        mesh.replace(vertices=v @ q),
        method=method,
        iterations=iterations,
        max_deviation=tol,  # type: ignore[arg-type]
    )
    np.testing.assert_allclose(out.vertices @ q, ref.vertices, atol=1e-9)
    np.testing.assert_allclose(report.displacement, moved)


def test_open_border_does_not_pull_inwards() -> None:
    rng = np.random.default_rng(3)
    y, x = np.mgrid[0:25, 0:25].astype(float)
    v = np.stack([x.ravel(), y.ravel(), rng.normal(0, 0.1, x.size)], axis=1)
    idx = np.arange(625).reshape(25, 25)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, d = idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    mesh = Mesh(v, np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)]))
    out, _ = smooth_mesh(mesh, method="laplacian", iterations=20)
    border = np.zeros(625, dtype=bool)
    border[idx[0]] = border[idx[-1]] = border[idx[:, 0]] = border[idx[:, -1]] = True
    span = np.ptp(out.vertices[:, :2], axis=0)
    assert np.all(span > 23.5)  # border vertices slide along the border, the area stays
    assert np.abs(out.vertices[~border, 2]).std() < 0.3 * np.abs(v[~border, 2]).std()
    fixed, _ = smooth_mesh(mesh, iterations=5, fix_boundary=True)
    np.testing.assert_array_equal(fixed.vertices[border], mesh.vertices[border])


def test_weights_are_row_stochastic() -> None:
    mesh, _ = noisy_sphere()
    for kind in ("uniform", "cotangent"):
        w = smoothing_weights(mesh, weights=kind)  # type: ignore[arg-type]
        np.testing.assert_allclose(np.asarray(w.sum(axis=1)).ravel(), 1.0)
        assert w.data.min() >= 0


def test_bad_input() -> None:
    mesh, _ = noisy_sphere()
    for kwargs, pattern in [
        ({"method": "gauss"}, "method"),
        ({"iterations": 0}, "iterations"),
        ({"lambda_": 1.5}, "lambda_"),
        ({"mu": -0.1}, "mu"),
        ({"max_deviation": 0.0}, "max_deviation"),
        ({"weights": "mean"}, "weights"),
    ]:
        with pytest.raises(ValidationError, match=pattern):
            smooth_mesh(mesh, **kwargs)  # type: ignore[arg-type]
    with pytest.raises(ValidationError, match="empty face list"):
        smooth_mesh(Mesh(np.zeros((3, 3)), np.zeros((0, 3), np.int64)))
    fin = Mesh([*np.eye(3).tolist(), [1.0, 1, 1], [2, 2, 2]], [[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    with pytest.raises(DegenerateGeometryError, match="edge-manifold"):
        smooth_mesh(fin)
