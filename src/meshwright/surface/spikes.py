"""Spike removal, seed 000's "spikes removal (surface straighten)".

A spike is a vertex standing out of the surface formed by its neighbours. For every vertex ``i``
with one-ring neighbours ``N(i)``:

* ``m_i`` is the mean of the neighbours and ``n_i`` the normal of the plane fitted to them
  (smallest principal axis of their scatter: the spike itself does not tilt it, unlike the
  mesh's vertex normal);
* the offset ``d_i = (x_i - m_i) . n_i`` is the height of the vertex above that plane, and
  ``h_i`` the mean distance of the neighbours from ``m_i`` (the local edge length);
* the score ``s_i = |d_i| / h_i`` is scale-free. A smooth surface of curvature ``k`` gives
  ``s ~ k h / 2``; a vertex pushed out by more than its edge length gives ``s > 1``.

Vertices with ``s_i`` above ``threshold`` (given, or the robust ``median + 8 MAD`` of all scores
and at least 0.5) are moved back onto the neighbours' plane (``x_i - d_i n_i``, tangential
position kept). A spike also tilts its neighbours' planes, so each pass fixes only the vertices
whose score is the largest of their ring; the detection then repeats on the straightened mesh
(``iterations``), which also removes clusters of adjacent spikes one vertex at a time. Finally
the fixed vertices are projected onto their (now straight) rings a few more times, so adjacent
spikes fixed against each other settle onto the surface.

Hand-written (sparse numpy): neither Open3D, trimesh nor pymeshlab has a spike filter that
reports which vertices it changed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from meshwright.core.checks import check_positive
from meshwright.core.errors import ValidationError
from meshwright.core.mesh import Mesh
from meshwright.surface.topology import boundary_edges, require_edit_mesh, vertex_adjacency

__all__ = ["SpikeReport", "remove_spikes", "spike_scores"]

_SETTLE_PASSES = 3


@dataclass(frozen=True, eq=False)
class SpikeReport:
    """What :func:`remove_spikes` changed.

    Attributes:
        fixed: (n,) bool, True for every vertex moved back.
        displacement: (n,) float64 distance each vertex moved, mesh unit.
        threshold: the score threshold used (dimensionless).
        passes: detection passes run (stops early when a pass finds nothing).
    """

    fixed: np.ndarray
    displacement: np.ndarray
    threshold: float
    passes: int

    @property
    def n_fixed(self) -> int:
        return int(np.count_nonzero(self.fixed))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        moved = self.displacement[self.fixed]
        return {
            "n_fixed": self.n_fixed,
            "threshold": self.threshold,
            "passes": self.passes,
            "max_displacement": float(moved.max()) if moved.size else 0.0,
        }


def _ring_planes(
    vertices: np.ndarray, faces: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per vertex: neighbour mean (n, 3), plane normal (n, 3), ring size h (n,), degree (n,)."""
    n = vertices.shape[0]
    adj = vertex_adjacency(faces, n)
    deg = np.asarray(adj.sum(axis=1)).ravel()
    inv = np.divide(1.0, deg, out=np.zeros_like(deg), where=deg > 0)
    mean = (adj @ vertices) * inv[:, None]
    outer = np.einsum("ij,ik->ijk", vertices, vertices, optimize=False).reshape(n, 9)
    second = ((adj @ outer) * inv[:, None]).reshape(n, 3, 3)
    cov = second - np.einsum("ij,ik->ijk", mean, mean, optimize=False)
    _, vecs = np.linalg.eigh(cov)
    normal = vecs[:, :, 0]
    # mean distance of the neighbours from their mean
    coo = adj.tocoo()
    dist = np.linalg.norm(vertices[coo.col] - mean[coo.row], axis=1)
    h = np.bincount(coo.row, weights=dist, minlength=n) * inv
    return mean, normal, h, deg


def spike_scores(mesh: Mesh) -> tuple[np.ndarray, np.ndarray]:
    """Spike score of every vertex and its signed offset from the neighbours' plane.

    Args:
        mesh: triangle mesh, vertices (n, 3) float64 in the mesh unit.

    Returns:
        scores: (n,) float64 ``|d| / h`` (dimensionless; 0 where undefined: fewer than three
            neighbours, or boundary vertices).
        offsets: (n,) float64 ``d`` along the fitted normal, mesh unit.
    """
    require_edit_mesh(mesh.faces, operation="spike detection")
    v = np.asarray(mesh.vertices)
    mean, normal, h, deg = _ring_planes(v, np.asarray(mesh.faces))
    offsets = np.einsum("ij,ij->i", v - mean, normal, optimize=False)
    scores = np.divide(np.abs(offsets), h, out=np.zeros_like(h), where=h > 0)
    border = np.unique(boundary_edges(mesh.faces))
    valid = deg >= 3
    valid[border] = False  # a one-sided ring: the offset measures the border, not a spike
    scores[~valid] = 0.0
    offsets[~valid] = 0.0
    return scores, offsets


def remove_spikes(
    mesh: Mesh, *, threshold: float | None = None, iterations: int = 5
) -> tuple[Mesh, SpikeReport]:
    """Move spike vertices back onto the plane of their neighbours.

    Args:
        mesh: edge-manifold triangle mesh; vertices (n, 3) float64 in the mesh unit.
        threshold: score ``|d| / h`` above which a vertex is a spike (dimensionless, see the
            module docstring); None: ``max(0.5, median + 8 * 1.4826 * MAD)`` of the scores.
        iterations: at most this many detect-and-fix passes (>= 1).

    Returns:
        (mesh, report): a new Mesh (same faces and per-vertex data; vertex normals, if stored,
        are recomputed at the moved vertices) and a :class:`SpikeReport`.

    Raises:
        ValidationError: empty mesh, bad ``threshold`` or ``iterations``.
        DegenerateGeometryError: non-manifold edges.
    """
    require_edit_mesh(mesh.faces, operation="remove_spikes")
    if int(iterations) != iterations or iterations < 1:
        raise ValidationError(f"`iterations` must be an integer >= 1, got {iterations!r}")
    if threshold is not None:
        threshold = check_positive(threshold, "threshold")
    current = mesh
    fixed = np.zeros(mesh.n_vertices, dtype=bool)
    used = threshold
    passes = 0
    for _ in range(int(iterations)):
        scores, offsets = spike_scores(current)
        if used is None:
            active = scores[scores > 0]
            if active.size == 0:
                used = 0.5
            else:
                med = float(np.median(active))
                mad = float(np.median(np.abs(active - med)))
                used = max(0.5, med + 8.0 * 1.4826 * mad)
        passes += 1
        candidates = scores > used
        if not np.any(candidates):
            break
        # a spike tilts its neighbours' planes too: fix only the local maxima, then look again
        adj = vertex_adjacency(current.faces, current.n_vertices)
        ring_max = np.asarray(adj.multiply(scores[None, :]).max(axis=1).todense()).ravel()
        spikes = candidates & (scores >= ring_max)
        _, normal, _, _ = _ring_planes(np.asarray(current.vertices), np.asarray(current.faces))
        v = np.array(current.vertices)
        v[spikes] -= offsets[spikes, None] * normal[spikes]
        current = current.replace(vertices=v)
        fixed |= spikes
    for _ in range(_SETTLE_PASSES if np.any(fixed) else 0):
        v = np.array(current.vertices)
        mean, normal, _, _ = _ring_planes(v, np.asarray(current.faces))
        offsets = np.einsum("ij,ij->i", v[fixed] - mean[fixed], normal[fixed], optimize=False)
        v[fixed] -= offsets[:, None] * normal[fixed]
        current = current.replace(vertices=v)
    displacement = np.linalg.norm(current.vertices - mesh.vertices, axis=1)
    if mesh.vertex_normals is not None and np.any(fixed):
        fresh = current.replace(vertex_normals=None).computed_vertex_normals()
        normals = np.array(mesh.vertex_normals)
        normals[fixed] = fresh[fixed]
        current = current.replace(vertex_normals=normals)
    report = SpikeReport(fixed, displacement, float(used if used is not None else 0.5), passes)
    return current, report
