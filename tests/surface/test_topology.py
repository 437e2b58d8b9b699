"""Topology helpers: edge counts, boundary loops, manifold checks, Euler characteristic."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from hypothesis import given
from hypothesis import strategies as st

from meshwright.core.errors import ValidationError
from meshwright.surface.topology import (
    boundary_edges,
    boundary_loops,
    edge_face_counts,
    euler_characteristic,
    is_edge_manifold,
    is_watertight,
    non_manifold_edges,
    non_manifold_vertices,
    vertex_adjacency,
)


def grid_faces(rows: int, cols: int) -> np.ndarray:
    """Faces of a rows x cols vertex grid (two triangles a cell), counter-clockwise."""
    idx = np.arange(rows * cols).reshape(rows, cols)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, d = idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    return np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)]).astype(np.int64)


def sphere_faces() -> np.ndarray:
    return np.asarray(trimesh.creation.icosphere(subdivisions=2).faces, dtype=np.int64)


def test_edge_counts_of_two_triangles() -> None:
    edges, counts = edge_face_counts(np.array([[0, 1, 2], [2, 1, 3]]))
    assert edges.tolist() == [[0, 1], [0, 2], [1, 2], [1, 3], [2, 3]]
    assert counts.tolist() == [1, 1, 2, 1, 1]
    assert edges.dtype == np.int64 and counts.dtype == np.int64


def test_closed_sphere() -> None:
    f = sphere_faces()
    edges, counts = edge_face_counts(f)
    assert np.all(counts == 2)
    assert edges.shape[0] == 3 * f.shape[0] // 2
    assert is_watertight(f) and is_edge_manifold(f)
    assert euler_characteristic(f) == 2
    assert boundary_loops(f) == []
    assert boundary_edges(f).shape == (0, 2)
    assert non_manifold_vertices(f).size == 0


def test_grid_has_one_ordered_outer_loop() -> None:
    f = grid_faces(5, 7)
    loops = boundary_loops(f)
    assert len(loops) == 1
    loop = loops[0]
    assert loop.size == 2 * (5 - 1) + 2 * (7 - 1)
    # consecutive loop vertices are boundary edges oriented as in their faces
    directed = {tuple(e) for e in boundary_edges(f).tolist()}
    steps = {(int(a), int(b)) for a, b in zip(loop, np.roll(loop, -1), strict=True)}
    assert steps == directed
    assert euler_characteristic(f) == 1
    assert not is_watertight(f)


def test_punched_holes_give_one_loop_each_sorted_longest_first() -> None:
    f = grid_faces(12, 12)
    idx = np.arange(144).reshape(12, 12)
    # remove the faces around vertex (3, 3) (a hexagonal hole) and a 2x2-cell block at (7, 7)
    around = np.any(f == idx[3, 3], axis=1)
    block = np.isin(f, idx[7:10, 7:10]).all(axis=1)
    kept = f[~(around | block)]
    loops = boundary_loops(kept)
    assert [loop.size for loop in loops] == [44, 8, 6]
    assert set(loops[2].tolist()) == set(np.unique(f[around]).tolist()) - {int(idx[3, 3])}


def test_loops_touching_at_a_vertex_are_split() -> None:
    bowtie = np.array([[0, 1, 2], [0, 3, 4]])
    loops = boundary_loops(bowtie)
    assert sorted(sorted(loop.tolist()) for loop in loops) == [[0, 1, 2], [0, 3, 4]]
    assert non_manifold_vertices(bowtie).tolist() == [0]
    assert is_edge_manifold(bowtie)


def test_non_manifold_edge() -> None:
    fin = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    assert not is_edge_manifold(fin)
    assert non_manifold_edges(fin).tolist() == [[0, 1]]
    assert non_manifold_vertices(fin).tolist() == [0, 1]


def test_inconsistent_orientation_still_forms_loops() -> None:
    f = grid_faces(4, 4).copy()
    f[3] = f[3, ::-1]  # one face flipped
    loops = boundary_loops(f)
    assert [loop.size for loop in loops] == [12]
    assert non_manifold_vertices(f).size == 0


def test_degenerate_face_adds_no_self_edge_to_the_border() -> None:
    f = np.concatenate([grid_faces(3, 3), [[4, 4, 5]]])
    assert not np.any(boundary_edges(f)[:, 0] == boundary_edges(f)[:, 1])
    assert [loop.size for loop in boundary_loops(f)] == [8]


def test_vertex_adjacency_is_symmetric_and_unweighted() -> None:
    f = sphere_faces()
    adj = vertex_adjacency(f, 162)
    assert (adj != adj.T).nnz == 0
    assert set(np.unique(adj.data).tolist()) == {1.0}
    degrees = np.asarray(adj.sum(axis=1)).ravel()
    assert sorted(set(degrees.tolist())) == [5.0, 6.0]  # icosphere valences
    assert adj.nnz == 2 * edge_face_counts(f)[0].shape[0]


def test_empty_and_bad_faces() -> None:
    empty = np.zeros((0, 3), np.int64)
    assert edge_face_counts(empty)[0].shape == (0, 2)
    assert boundary_loops(empty) == []
    assert is_edge_manifold(empty) and not is_watertight(empty)
    with pytest.raises(ValidationError, match="shape"):
        edge_face_counts(np.zeros((4, 4), np.int64))
    with pytest.raises(ValidationError, match=">= 0"):
        boundary_loops(np.array([[0, 1, -1]]))


@pytest.mark.slow  # 1000 hypothesis cases in CI: about 5-11 s
@given(st.integers(2, 9), st.integers(2, 9), st.integers(0, 2**32 - 1))
def test_relabelled_grids_keep_their_topology(rows: int, cols: int, seed: int) -> None:
    f = grid_faces(rows, cols)
    rng = np.random.default_rng(seed)
    perm = rng.permutation(rows * cols)
    g = perm[f][rng.permutation(f.shape[0])]
    loops = boundary_loops(g)
    assert len(loops) == 1 and loops[0].size == 2 * (rows - 1) + 2 * (cols - 1)
    assert euler_characteristic(g) == 1
    assert non_manifold_vertices(g).size == 0
