"""Filling unseen vertices: harmonic diffusion over the mesh graph, or a constant colour."""

from __future__ import annotations

import numpy as np
import pytest

from meshwright.core.errors import ValidationError
from meshwright.core.mesh import Mesh
from meshwright.texture.fill import DEFAULT_FILL, fill_unseen


def _grid(n: int = 41, size: float = 1.0) -> Mesh:
    """A regular n x n grid on [0, size]^2 (z = 0), two triangles per cell."""
    s = np.linspace(0.0, size, n)
    x, y = np.meshgrid(s, s)
    verts = np.column_stack([x.ravel(), y.ravel(), np.zeros(n * n)])
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, :-1], idx[1:, 1:]
    faces = np.concatenate(
        [np.stack([a, b, d], -1).reshape(-1, 3), np.stack([a, d, c], -1).reshape(-1, 3)]
    )
    return Mesh(verts, faces)


def _hole(mesh: Mesh, radius: float) -> np.ndarray:
    """(n,) bool seen: everything but a disc of ``radius`` around the grid's centre."""
    return np.linalg.norm(mesh.vertices[:, :2] - 0.5, axis=1) > radius


def test_linear_ramp_filled_exactly() -> None:
    mesh = _grid()
    v = mesh.vertices
    truth = np.column_stack([50 + 100 * v[:, 0], 200 - 80 * v[:, 1], 30 + 40 * v[:, 0]])
    seen = _hole(mesh, 0.2)
    colours = np.where(seen[:, None], truth, np.nan)
    out, n_filled = fill_unseen(mesh, colours, seen)
    assert n_filled == int((~seen).sum()) > 150
    np.testing.assert_allclose(out, truth, atol=1e-8)


def test_hole_in_a_smooth_field_filled_within_a_small_error() -> None:
    """A smooth (non-harmonic) colour field with a hole of 30 % of the grid's width: the
    filled colours are within 3 DN of the truth (the field varies by ~90 DN over the hole),
    much better than the mean seen colour."""
    mesh = _grid(61)
    x, y = mesh.vertices[:, 0], mesh.vertices[:, 1]
    truth = np.column_stack(
        [
            128 + 60 * np.sin(2.0 * x) * np.cos(1.5 * y),
            100 + 50 * x * y,
            180 - 40 * (x - 0.3) ** 2,
        ]
    )
    seen = _hole(mesh, 0.15)
    out, n_filled = fill_unseen(mesh, np.where(seen[:, None], truth, 0.0), seen)
    hole = ~seen
    err = np.abs(out[hole] - truth[hole]).max()
    mean_err = np.abs(truth[seen].mean(axis=0) - truth[hole]).max()
    assert err < 3.0
    assert mean_err > 5 * err
    np.testing.assert_array_equal(out[seen], truth[seen])
    assert n_filled == int(hole.sum())


def test_constant_fill_colour() -> None:
    mesh = _grid(11)
    seen = _hole(mesh, 0.3)
    colours = np.full((mesh.n_vertices, 3), 10.0)
    out, n_filled = fill_unseen(mesh, colours, seen, fill_colour=(224, 172, 150))
    assert n_filled == int((~seen).sum())
    np.testing.assert_array_equal(out[~seen], np.tile([224.0, 172.0, 150.0], (n_filled, 1)))
    np.testing.assert_array_equal(out[seen], 10.0)


def test_parts_without_any_seen_vertex_get_the_mean_seen_colour() -> None:
    a = _grid(5)
    b = _grid(5)
    shift = np.array([2.0, 0.0, 0.0])
    verts = np.concatenate([a.vertices, b.vertices + shift, [[9.0, 9.0, 9.0]]])
    faces = np.concatenate([a.faces, b.faces + a.n_vertices])
    mesh = Mesh(verts, faces)  # two grids and a vertex in no face
    n = mesh.n_vertices
    seen = np.zeros(n, dtype=bool)
    seen[:25] = True
    colours = np.zeros((n, 3))
    colours[:25] = np.linspace(0, 100, 25)[:, None]
    out, n_filled = fill_unseen(mesh, colours, seen)
    assert n_filled == 26
    np.testing.assert_allclose(out[25:], 50.0)
    nothing, count = fill_unseen(mesh, colours, np.zeros(n, dtype=bool))
    assert count == n
    np.testing.assert_array_equal(nothing, np.tile(DEFAULT_FILL, (n, 1)))
    same, none = fill_unseen(mesh, colours, np.ones(n, dtype=bool))
    assert none == 0
    np.testing.assert_array_equal(same, colours)


def test_fill_errors() -> None:
    mesh = _grid(5)
    seen = np.ones(mesh.n_vertices, dtype=bool)
    colours = np.zeros((mesh.n_vertices, 3))
    with pytest.raises(ValidationError, match="`fill_colour` must be three values R, G, B"):
        fill_unseen(mesh, colours, ~seen, fill_colour=(300, 0, 0))
    with pytest.raises(ValidationError, match="`colours` are not finite at 1 seen vertices"):
        bad = colours.copy()
        bad[3] = np.nan
        fill_unseen(mesh, bad, seen)
    with pytest.raises(ValidationError, match=r"`seen` must have shape \(25\), got \(5,\)"):
        fill_unseen(mesh, colours, seen[:5])
