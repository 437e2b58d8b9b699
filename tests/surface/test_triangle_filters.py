"""Triangle filters on small meshes with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from meshwright.core.errors import ValidationError
from meshwright.core.mesh import Mesh
from meshwright.surface.triangle_filters import (
    combined_mask,
    edge_lengths,
    filter_max_edge,
    filter_normal_angle,
    filter_view_angle,
    keep_faces,
    max_edge_mask,
    normal_angle_mask,
    remove_unused_vertices,
    view_angle_mask,
)


def _known_mesh() -> Mesh:
    """Face 0, 1: the unit square at z=0 (normal +z); face 2: a vertical wall (normal -y),
    edges 1; face 3: a flat triangle with a 10-long edge; face 4: degenerate (zero area);
    face 5: tilted 45 degrees about x. Vertex 11 is unused."""
    v = np.array(
        [
            [0, 0, 0],
            [1, 0, 0],
            [1, 1, 0],
            [0, 1, 0],  # square
            [0, 0, 1],
            [1, 0, 1],  # wall above the square's y=0 edge
            [20, 0, 0],
            [30, 0, 0],
            [25, 1, 0],  # long flat triangle
            [5, 5, 0],  # degenerate with 0 and 2
            [0, 2, 1],
            [9, 9, 9],  # tilted (with 3 and 2), unused
        ],
        dtype=np.float64,
    )
    f = np.array([[0, 1, 2], [0, 2, 3], [0, 5, 4], [6, 7, 8], [0, 2, 9], [3, 2, 10]])
    colors = np.arange(36, dtype=np.uint8).reshape(12, 3)
    return Mesh(
        v,
        f,
        vertex_colors=colors,
        vertex_attributes={"id": np.arange(12)},
        face_attributes={"label": np.arange(6) * 10},
        uvs=np.zeros((6, 3, 2)) + np.arange(6)[:, None, None],
        unit="m",
    )


def test_edge_lengths_and_max_edge() -> None:
    mesh = _known_mesh()
    e = edge_lengths(mesh)
    np.testing.assert_allclose(e[0], [1.0, 1.0, np.sqrt(2.0)])
    np.testing.assert_array_equal(max_edge_mask(mesh, 2.0), [True, True, True, False, False, True])
    res = filter_max_edge(mesh, 2.0)
    assert res.n_removed == 2
    np.testing.assert_array_equal(res.kept, max_edge_mask(mesh, 2.0))
    # vertices 6, 7, 8, 9 and the unused 11 are gone; data follows
    np.testing.assert_array_equal(res.mesh.vertex_attributes["id"], [0, 1, 2, 3, 4, 5, 10])
    assert mesh.vertex_colors is not None
    np.testing.assert_array_equal(
        res.mesh.vertex_colors, mesh.vertex_colors[[0, 1, 2, 3, 4, 5, 10]]
    )
    np.testing.assert_array_equal(res.mesh.face_attributes["label"], [0, 10, 20, 50])
    assert res.mesh.uvs is not None and res.mesh.uvs[:, 0, 0].tolist() == [0, 1, 2, 5]
    np.testing.assert_array_equal(res.mesh.triangles(), mesh.triangles()[res.kept])


def test_normal_angle_two_sided_and_one_sided() -> None:
    mesh = _known_mesh()
    up = np.array([0.0, 0.0, 3.0])
    np.testing.assert_array_equal(
        normal_angle_mask(mesh, up, 30.0), [True, True, False, True, False, False]
    )
    np.testing.assert_array_equal(
        normal_angle_mask(mesh, up, 46.0), [True, True, False, True, False, True]
    )
    # the wall's normal is -y: within 10 degrees of +y only when two-sided
    y = np.array([0.0, 1.0, 0.0])
    assert normal_angle_mask(mesh, y, 10.0)[2]
    assert not normal_angle_mask(mesh, y, 10.0, two_sided=False)[2]
    res = filter_normal_angle(mesh, up, 80.0)  # seed 001: walls and the degenerate face go
    assert res.n_removed == 2
    assert res.mesh.n_faces == 4


def test_view_angle_from_a_viewpoint() -> None:
    mesh = _known_mesh()
    eye = np.array([0.5, -10.0, 0.5])  # in front of the wall, grazing the square
    kept = view_angle_mask(mesh, eye, 30.0)
    assert kept[2] and not kept[0] and not kept[1]
    res = filter_view_angle(mesh, np.array([0.5, 0.5, 100.0]), 10.0)
    np.testing.assert_array_equal(res.kept, [True, True, False, False, False, False])


def test_combined_counts_in_turn() -> None:
    mesh = _known_mesh()
    kept, removed = combined_mask(
        mesh,
        max_edge=2.0,
        direction=np.array([0.0, 0.0, 1.0]),
        max_normal_angle=30.0,
        viewpoint=np.array([0.5, 0.5, 100.0]),
        max_view_angle=10.0,
    )
    np.testing.assert_array_equal(kept, [True, True, False, False, False, False])
    assert removed == {"removed_max_edge": 2, "removed_normal_angle": 2, "removed_view_angle": 0}
    with pytest.raises(ValidationError, match="viewpoint"):
        combined_mask(mesh, max_view_angle=10.0)


def test_keep_faces_and_remove_unused() -> None:
    mesh = _known_mesh()
    out, index = remove_unused_vertices(mesh)
    np.testing.assert_array_equal(index, np.arange(11))
    np.testing.assert_array_equal(out.triangles(), mesh.triangles())
    same = keep_faces(mesh, np.ones(6, bool), remove_unused=False)
    assert same.n_vertices == 12
    with pytest.raises(ValidationError, match="kept"):
        keep_faces(mesh, np.ones(5, bool))
    empty = keep_faces(mesh, np.zeros(6, bool))
    assert empty.n_faces == 0 and empty.n_vertices == 0


def test_bad_options() -> None:
    mesh = _known_mesh()
    with pytest.raises(ValidationError, match="max_edge"):
        max_edge_mask(mesh, 0.0)
    with pytest.raises(ValidationError, match="non-zero"):
        normal_angle_mask(mesh, np.zeros(3), 10.0)
    with pytest.raises(ValidationError, match="degrees"):
        normal_angle_mask(mesh, np.ones(3), 190.0)
    with pytest.raises(ValidationError, match="viewpoint"):
        view_angle_mask(mesh, np.array([0.0, np.nan, 0.0]), 10.0)
