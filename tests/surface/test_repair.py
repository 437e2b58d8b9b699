"""Mesh repair: each fix on a mesh built to need it, counts, attributes, real meshes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from meshwright.core.errors import DegenerateGeometryError, ValidationError
from meshwright.core.mesh import Mesh
from meshwright.io import load
from meshwright.surface.quality import mesh_quality
from meshwright.surface.repair import is_manifold, repair_mesh


def _sphere(subdivisions: int = 2) -> Mesh:
    ico = trimesh.creation.icosphere(subdivisions=subdivisions)
    return Mesh(np.asarray(ico.vertices, float), np.asarray(ico.faces), unit="m")


def _counts_zero_except(counts: dict[str, int], **expected: int) -> None:
    for key, value in counts.items():
        assert value == expected.get(key, 0), (key, value)


def test_a_clean_mesh_is_unchanged() -> None:
    sphere = _sphere()
    result = repair_mesh(sphere)
    _counts_zero_except(result.counts)
    assert np.array_equal(result.mesh.faces, sphere.faces)
    assert np.array_equal(result.mesh.vertices, sphere.vertices)
    assert result.is_manifold and result.passes == 0


def test_split_seams_are_merged_exactly_or_within_a_distance() -> None:
    sphere = _sphere()
    # unweld: every face gets its own three vertices (a triangle soup)
    soup = Mesh(
        sphere.vertices[sphere.faces.reshape(-1)], np.arange(3 * sphere.n_faces).reshape(-1, 3)
    )
    result = repair_mesh(soup)
    assert result.counts["merged_vertices"] == soup.n_vertices - sphere.n_vertices
    assert result.mesh.n_vertices == sphere.n_vertices and result.is_manifold
    assert mesh_quality(result.mesh).is_closed
    # a little jitter: exact merging finds nothing, a tolerance merges them again
    rng = np.random.default_rng(0)
    jittered = soup.replace(vertices=soup.vertices + rng.normal(0, 1e-7, soup.vertices.shape))
    assert repair_mesh(jittered).counts["merged_vertices"] == 0
    merged = repair_mesh(jittered, merge_distance=1e-5)
    assert merged.mesh.n_vertices == sphere.n_vertices
    assert mesh_quality(merged.mesh).is_closed


def test_degenerate_duplicate_faces_and_unreferenced_vertices() -> None:
    sphere = _sphere(1)
    n = sphere.n_vertices
    a, b, c = sphere.faces[0]
    extra_vertices = np.r_[
        sphere.vertices, [[5.0, 5, 5]], [(sphere.vertices[a] + sphere.vertices[b]) / 2]
    ]
    faces = np.r_[
        sphere.faces,
        [[a, a, b]],  # repeated index
        [[a, n + 1, b]],  # zero area: the middle of edge a-b
        [[a, b, c]],  # duplicate
        [[c, b, a]],  # duplicate, reversed
    ]
    result = repair_mesh(Mesh(extra_vertices, faces))
    _counts_zero_except(
        result.counts, degenerate_faces=2, duplicate_faces=2, unreferenced_vertices=2
    )
    assert result.mesh.n_faces == sphere.n_faces and result.mesh.n_vertices == n
    assert mesh_quality(result.mesh).is_closed


def test_a_fin_on_a_closed_surface_is_removed() -> None:
    sphere = _sphere()
    a, b, _ = sphere.faces[0]
    v = np.r_[sphere.vertices, [sphere.vertices[a] * 1.5]]
    fin = Mesh(v, np.r_[sphere.faces, [[a, b, len(v) - 1]]])
    assert not mesh_quality(fin).is_edge_manifold
    result = repair_mesh(fin)
    _counts_zero_except(
        result.counts, non_manifold_edges=1, non_manifold_edge_faces=1, unreferenced_vertices=1
    )
    assert np.array_equal(result.mesh.faces, sphere.faces)  # the fin went, the sphere stayed
    q = mesh_quality(result.mesh)
    assert q.is_manifold and q.is_closed


def test_a_bow_tie_vertex_is_split_into_one_vertex_per_fan() -> None:
    v = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [-1, 0, 0], [-1, -1, 0]])
    colours = np.arange(15, dtype=np.uint8).reshape(5, 3)
    bow = Mesh(
        v,
        np.array([[0, 1, 2], [0, 3, 4]]),
        vertex_colors=colours,
        vertex_attributes={"id": np.arange(5)},
        face_attributes={"part": np.array([7, 8])},
    )
    assert mesh_quality(bow).n_non_manifold_vertices == 1
    result = repair_mesh(bow)
    _counts_zero_except(result.counts, non_manifold_vertices=1, split_vertices_added=1)
    out = result.mesh
    assert out.n_vertices == 6 and out.faces[0, 0] != out.faces[1, 0]
    assert np.array_equal(out.vertices[out.faces], v[bow.faces])  # the same triangles
    assert np.array_equal(out.vertex_colors[out.faces], colours[bow.faces])
    assert out.vertex_attributes["id"][5] == 0 and out.face_attributes["part"].tolist() == [7, 8]
    assert mesh_quality(out).is_manifold and is_manifold(out.faces)


def test_small_components_by_face_count_or_area_share() -> None:
    big = _sphere()
    small = _sphere(0)
    tiny = small.replace(vertices=small.vertices * 0.01 + 5.0)
    both = Mesh(
        np.r_[big.vertices, tiny.vertices],
        np.r_[big.faces, tiny.faces + big.n_vertices],
        face_attributes={"src": np.r_[np.zeros(big.n_faces, int), np.ones(tiny.n_faces, int)]},
    )
    kept = repair_mesh(both)
    assert kept.mesh.n_faces == both.n_faces  # by default nothing is dropped
    by_faces = repair_mesh(both, min_component_faces=21)
    _counts_zero_except(
        by_faces.counts,
        small_components=1,
        small_component_faces=20,
        unreferenced_vertices=12,
    )
    assert by_faces.mesh.n_faces == big.n_faces and not by_faces.mesh.face_attributes["src"].any()
    by_area = repair_mesh(both, min_component_area=0.001)  # the tiny one holds ~1e-4 of it
    assert by_area.mesh.n_faces == big.n_faces


def test_bad_options_and_nothing_left() -> None:
    sphere = _sphere(0)
    with pytest.raises(ValidationError, match="merge_distance"):
        repair_mesh(sphere, merge_distance=-1.0)
    with pytest.raises(ValidationError, match="min_component_faces"):
        repair_mesh(sphere, min_component_faces=0)
    with pytest.raises(ValidationError, match="min_component_area"):
        repair_mesh(sphere, min_component_area=1.5)
    with pytest.raises(ValidationError, match="no faces"):
        repair_mesh(sphere.replace(faces=np.zeros((0, 3), np.int64)))
    flat = Mesh(np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0]]), np.array([[0, 1, 2], [0, 0, 1]]))
    with pytest.raises(DegenerateGeometryError, match="nothing is left after repair: 2 degenerate"):
        repair_mesh(flat)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("name", "before", "expected"),
    [
        # cow: one bow-tie vertex, closed otherwise
        ("cow.obj", (1, 0), {"non_manifold_vertices": 1, "split_vertices_added": 1}),
        # beetle: 47 edges with three faces (45 bad vertices), two parts, 16 holes
        (
            "beetle.obj",
            (45, 47),
            {
                "non_manifold_edges": 47,
                "non_manifold_edge_faces": 28,
                "non_manifold_vertices": 2,
                "split_vertices_added": 2,
                "unreferenced_vertices": 2,
            },
        ),
    ],
)
def test_real_meshes_pass_the_manifold_check(
    data_dir: Path, name: str, before: tuple[int, int], expected: dict[str, int]
) -> None:
    mesh = load(data_dir / "meshes/common3d" / name)
    q0 = mesh_quality(mesh)
    assert not q0.is_manifold
    assert (q0.n_non_manifold_vertices, q0.n_non_manifold_edges) == before
    result = repair_mesh(mesh)
    _counts_zero_except(result.counts, **expected)
    q = mesh_quality(result.mesh)
    assert q.is_manifold and result.is_manifold
    assert q.n_components == q0.n_components
    # the surface itself stays: every repaired vertex is an input vertex
    from scipy.spatial import cKDTree

    assert cKDTree(mesh.vertices).query(result.mesh.vertices)[0].max() == 0.0
    lost = 1 - result.mesh.area() / mesh.area()
    assert 0 <= lost < 0.005  # beetle: 0.44 % of the area sat on the fins
