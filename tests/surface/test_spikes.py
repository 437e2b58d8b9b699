"""Spike removal: planted spikes on a noisy plane and sphere are found and put back."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from meshwright.core.errors import DegenerateGeometryError, ValidationError
from meshwright.core.mesh import Mesh
from meshwright.surface.spikes import remove_spikes, spike_scores


def grid_mesh(rows: int, cols: int, z: np.ndarray | None = None) -> Mesh:
    y, x = np.mgrid[0:rows, 0:cols].astype(float)
    zz = np.zeros(x.size) if z is None else z.ravel()
    v = np.stack([x.ravel(), y.ravel(), zz], axis=1)
    idx = np.arange(rows * cols).reshape(rows, cols)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, d = idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    return Mesh(v, np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)]))


def precision_recall(found: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    hits = np.intersect1d(np.flatnonzero(found), truth).size
    return hits / max(int(found.sum()), 1), hits / truth.size


def test_spikes_on_a_noisy_sphere() -> None:
    rng = np.random.default_rng(1)
    s = trimesh.creation.icosphere(subdivisions=4)
    f = np.asarray(s.faces)
    v = np.asarray(s.vertices) * (1 + rng.normal(0, 0.003, (len(s.vertices), 1)))  # 5 % of h
    edge = float(np.linalg.norm(v[f[:, 0]] - v[f[:, 1]], axis=1).mean())
    truth = rng.choice(len(v), 40, replace=False)
    height = rng.uniform(1.5, 4.0, truth.size) * edge * rng.choice([-1, 1], truth.size)
    spiky = v.copy()
    spiky[truth] += v[truth] / np.linalg.norm(v[truth], axis=1, keepdims=True) * height[:, None]
    colors = rng.integers(0, 256, (len(v), 3), dtype=np.uint8)
    mesh = Mesh(spiky, f, vertex_colors=colors, vertex_normals=np.asarray(s.vertex_normals))
    out, report = remove_spikes(mesh)
    precision, recall = precision_recall(report.fixed, truth)
    assert precision == 1.0 and recall == 1.0  # measured: 1.0 / 1.0
    radial = np.abs(np.linalg.norm(out.vertices[truth], axis=1) - 1.0)
    assert radial.max() < 0.25 * edge  # measured 0.19 edge (two adjacent spikes)
    assert np.median(radial) < 0.06 * edge
    untouched = ~report.fixed
    np.testing.assert_array_equal(out.vertices[untouched], mesh.vertices[untouched])
    np.testing.assert_array_equal(out.vertex_colors, colors)
    np.testing.assert_array_equal(out.faces, mesh.faces)
    assert out.vertex_normals is not None
    fixed_normals = out.vertex_normals[report.fixed]
    radial_dirs = (
        out.vertices[report.fixed] / np.linalg.norm(out.vertices[report.fixed], axis=1)[:, None]
    )
    assert np.einsum("ij,ij->i", fixed_normals, radial_dirs).min() > 0.95
    np.testing.assert_allclose(
        report.displacement[truth], np.abs(height), rtol=0.3
    )  # each spike moved back by about its height
    summary = report.to_dict()
    assert summary["n_fixed"] == 40 and summary["threshold"] >= 0.5


def test_spikes_on_a_plane_with_an_explicit_threshold() -> None:
    rng = np.random.default_rng(4)
    mesh = grid_mesh(40, 40, rng.normal(0, 0.02, (40, 40)))
    inner = np.arange(1600).reshape(40, 40)[2:-2, 2:-2].ravel()
    truth = rng.choice(inner, 25, replace=False)
    v = np.array(mesh.vertices)
    v[truth, 2] += rng.choice([-1, 1], truth.size) * rng.uniform(2, 5, truth.size)
    spiky = mesh.replace(vertices=v)
    scores, offsets = spike_scores(spiky)
    assert scores[truth].min() > 1.0 and np.delete(scores, truth).max() < 1.0
    assert np.all(np.sign(offsets[truth]) == np.sign(v[truth, 2]))
    out, report = remove_spikes(spiky, threshold=1.0)
    assert precision_recall(report.fixed, truth) == (1.0, 1.0)
    assert np.abs(out.vertices[truth, 2]).max() < 0.1
    assert report.passes >= 2  # the last pass found nothing more


def test_clean_surfaces_and_sharp_ridges_are_left_alone() -> None:
    sphere = trimesh.creation.icosphere(subdivisions=3)
    _, report = remove_spikes(Mesh(np.asarray(sphere.vertices), np.asarray(sphere.faces)))
    assert report.n_fixed == 0 and report.passes == 1
    _, x = np.mgrid[0:30, 0:30].astype(float)
    roof = grid_mesh(30, 30, 10.0 - np.abs(x - 14.5) * 0.8)  # a ridge line, 77 degrees
    out, report = remove_spikes(roof)
    assert report.n_fixed == 0
    np.testing.assert_array_equal(out.vertices, roof.vertices)


def test_bad_input() -> None:
    mesh = grid_mesh(5, 5)
    with pytest.raises(ValidationError, match="threshold"):
        remove_spikes(mesh, threshold=0.0)
    with pytest.raises(ValidationError, match="iterations"):
        remove_spikes(mesh, iterations=0)
    with pytest.raises(ValidationError, match="empty face list"):
        remove_spikes(Mesh(np.zeros((3, 3)), np.zeros((0, 3), np.int64)))
    fin = Mesh([*np.eye(3).tolist(), [1.0, 1, 1], [2, 2, 2]], [[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    with pytest.raises(DegenerateGeometryError, match="edge-manifold"):
        remove_spikes(fin)
