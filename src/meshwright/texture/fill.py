"""Colour for the parts of a mesh that no photo sees.

Seed 002: "Some parts on the 3D texture model haven't obtained color information from the 2D
images ... these parts are covered with the skin color" (a constant colour: ``fill_colour``).
The default here is better for anything but a uniform surface: the colours of the seen vertices
are diffused into the unseen ones over the mesh's edge graph, i.e. the unseen colours solve the
discrete Laplace equation ``sum_j w_ij (x_i - x_j) = 0`` with the seen vertices fixed (harmonic
interpolation, a sparse symmetric positive definite system solved by SuperLU through
``scipy.sparse.linalg.spsolve``), with edge weights ``w_ij = 1 / |v_i - v_j|`` so that the
result does not depend on how finely the mesh is cut. A hole is thus filled smoothly from its
rim; a linear colour ramp across a flat hole is reproduced exactly where the vertex
neighbourhoods are point-symmetric (regular grids), approximately elsewhere. (Cotangent weights
would reproduce it on any planar mesh but turn negative on obtuse triangles, losing the maximum
principle: filled colours could leave the range of the seen ones.) Unseen vertices in a
connected part of the mesh without a single seen vertex (a separate component that no photo
sees, a vertex in no face) get the mean seen colour.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.sparse.linalg import spsolve

from meshwright.core.checks import check_array
from meshwright.core.errors import ValidationError
from meshwright.core.mesh import Mesh
from meshwright.surface.topology import vertex_adjacency

__all__ = ["DEFAULT_FILL", "fill_unseen"]

#: The colour of unseen vertices when nothing at all is seen and no ``fill_colour`` is given.
DEFAULT_FILL = (128, 128, 128)


def _fill_colour(value: Sequence[int] | None) -> np.ndarray | None:
    if value is None:
        return None
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (3,) or not np.isfinite(arr).all() or arr.min() < 0 or arr.max() > 255:
        raise ValidationError(
            f"`fill_colour` must be three values R, G, B in [0, 255], got {value!r}"
        )
    return arr


def _edge_weights(mesh: Mesh) -> sp.csr_matrix:
    """(n, n) symmetric CSR matrix of inverse edge lengths of the mesh's edges."""
    adj = vertex_adjacency(mesh.faces, mesh.n_vertices)
    rows = np.repeat(np.arange(mesh.n_vertices), np.diff(adj.indptr))
    length = np.linalg.norm(mesh.vertices[rows] - mesh.vertices[adj.indices], axis=1)
    pos = length > 0
    w = np.divide(1.0, length, out=np.zeros_like(length), where=pos)
    # Coincident vertices: as strongly tied as the closest distinct pair.
    w[~pos] = w[pos].max() if pos.any() else 1.0
    adj.data = w
    return adj


def fill_unseen(
    mesh: Mesh,
    colours: np.ndarray,
    seen: np.ndarray,
    *,
    fill_colour: Sequence[int] | None = None,
) -> tuple[np.ndarray, int]:
    """Colours for the unseen vertices of ``mesh``.

    Args:
        mesh: the mesh (n vertices); its faces give the edge graph.
        colours: (n, 3) float64 per-vertex colours, digital numbers; the values of unseen
            vertices are ignored (NaN allowed there).
        seen: (n,) bool: the vertex got colour from a photo.
        fill_colour: R, G, B in [0, 255]: every unseen vertex gets this colour (seed 002's
            skin colour). Default (None): harmonic interpolation from the seen vertices over
            the edge graph; unseen vertices in parts of the mesh without a seen vertex get the
            mean seen colour (mid grey when nothing is seen).

    Returns:
        (n, 3) float64 colours (seen vertices unchanged) and the number of vertices filled.

    Raises:
        ValidationError: bad shapes, a non-finite colour at a seen vertex or a bad
            ``fill_colour``.
    """
    n = mesh.n_vertices
    s = check_array(seen, "seen", shape=(n,), dtype=bool)
    c = check_array(colours, "colours", shape=(n, 3), dtype=np.float64, finite=False)
    if not np.isfinite(c[s]).all():
        bad = int(np.count_nonzero(~np.isfinite(c[s]).all(axis=1)))
        raise ValidationError(f"`colours` are not finite at {bad} seen vertices")
    fill = _fill_colour(fill_colour)
    out = np.array(c, dtype=np.float64)
    unseen = np.flatnonzero(~s)
    if not len(unseen):
        return out, 0
    if fill is not None:
        out[unseen] = fill
        return out, len(unseen)
    default = c[s].mean(axis=0) if s.any() else np.asarray(DEFAULT_FILL, dtype=np.float64)
    weights = _edge_weights(mesh)
    rows = weights[unseen]
    w_uu = rows[:, unseen]
    w_us = rows[:, np.flatnonzero(s)]
    # Connected parts of the unseen subgraph; a part that touches no seen vertex cannot be
    # diffused into.
    _, label = connected_components(w_uu, directed=False)
    touches = np.zeros(label.max() + 1 if len(label) else 0, dtype=bool)
    touches[label[np.asarray(w_us.sum(axis=1)).ravel() > 0]] = True
    reach = touches[label]
    out[unseen[~reach]] = default
    if reach.any():
        sel = np.flatnonzero(reach)
        degree = np.asarray(rows.sum(axis=1)).ravel()[sel]
        lap_uu = (sp.diags(degree) - w_uu[sel][:, sel]).tocsc()
        rhs = w_us[sel] @ c[s]
        x = spsolve(lap_uu, rhs)
        out[unseen[sel]] = np.clip(np.asarray(x).reshape(len(sel), 3), 0.0, 255.0)
    return out, len(unseen)
