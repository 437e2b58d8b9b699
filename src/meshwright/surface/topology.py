"""Mesh topology on face arrays: edges, boundary loops, manifold checks, vertex adjacency.

Plain functions of a ``(m, 3) int64`` face array, shared by the editing modules (holes, spikes,
smoothing) and by ``surface.quality``. Conventions:

* an *edge* is an unordered vertex pair, stored as ``(u, v)`` with ``u < v``;
* a *boundary edge* belongs to exactly one face; an edge shared by more than two faces is
  *non-manifold* and is not a boundary edge;
* boundary loops are ordered along the orientation of their faces: for a boundary edge ``(a, b)``
  that appears as ``a -> b`` in its face, the loop runs ``a, b, ...``. A triangle closing the hole
  therefore uses the edge as ``b -> a``.

Hand-written (vectorised numpy + ``scipy.sparse.csgraph``) because trimesh's equivalents need a
``Trimesh`` object, merge vertices on construction and do not split boundary loops that touch
at a vertex; Open3D's ``get_non_manifold_vertices`` needs a conversion per call.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from meshwright.core.checks import check_array
from meshwright.core.errors import DegenerateGeometryError, ValidationError

__all__ = [
    "EdgeGroups",
    "boundary_edges",
    "boundary_loops",
    "corner_fans",
    "edge_face_counts",
    "edge_groups",
    "euler_characteristic",
    "is_edge_manifold",
    "is_watertight",
    "non_manifold_edges",
    "non_manifold_vertices",
    "require_edit_mesh",
    "vertex_adjacency",
]


def _faces(faces: np.ndarray) -> np.ndarray:
    arr = np.asarray(faces)
    if arr.size == 0:
        arr = arr.reshape(0, 3)
    out: np.ndarray = check_array(arr, "faces", shape=(None, 3), dtype=np.int64)
    if out.size and out.min() < 0:
        raise ValidationError(f"`faces` must hold vertex indices >= 0, got {int(out.min())}")
    return out


def _half_edges(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Directed half-edges ``(3m, 2)``: half-edge ``3 f + k`` runs faces[f, k] -> faces[f, k+1]."""
    tail = faces.reshape(-1)
    head = faces[:, [1, 2, 0]].reshape(-1)
    return tail, head


def _edge_keys(tail: np.ndarray, head: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.int64]:
    lo = np.minimum(tail, head)
    hi = np.maximum(tail, head)
    base = np.int64(max(int(hi.max(initial=0)) + 1, 1))
    return lo * base + hi, lo, base


@dataclass(frozen=True)
class EdgeGroups:
    """The half-edges of a face array grouped by undirected edge.

    Attributes:
        tail, head: (3m,) int64 vertices of the half-edges: half-edge ``3 f + k`` runs
            ``faces[f, k] -> faces[f, (k + 1) % 3]``.
        order: (3m,) int64 half-edges sorted by edge (stable: within an edge by face).
        start, count: (k,) int64 per edge, in the order of :func:`edge_face_counts`: edge
            ``e``'s half-edges are ``order[start[e] : start[e] + count[e]]`` (``count`` is its
            number of faces).
    """

    tail: np.ndarray
    head: np.ndarray
    order: np.ndarray
    start: np.ndarray
    count: np.ndarray


def edge_groups(faces: np.ndarray) -> EdgeGroups:
    """Group the half-edges of ``faces`` ((m, 3) int64 vertex indices) by undirected edge."""
    f = _faces(faces)
    tail, head = _half_edges(f)
    keys, _, _ = _edge_keys(tail, head)
    order = np.argsort(keys, kind="stable")
    _, start, count = np.unique(keys[order], return_index=True, return_counts=True)
    return EdgeGroups(tail, head, order, start.astype(np.int64), count.astype(np.int64))


def edge_face_counts(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unique undirected edges and the number of faces using each.

    Args:
        faces: (m, 3) int64 vertex indices.

    Returns:
        edges: (k, 2) int64, each row ``(u, v)`` with ``u < v``, sorted lexicographically.
        counts: (k,) int64 number of faces containing the edge (1 boundary, 2 interior,
            > 2 non-manifold).

    Example:
        >>> e, c = edge_face_counts(np.array([[0, 1, 2], [2, 1, 3]]))
        >>> e.tolist(), c.tolist()
        ([[0, 1], [0, 2], [1, 2], [1, 3], [2, 3]], [1, 1, 2, 1, 1])
    """
    f = _faces(faces)
    if f.shape[0] == 0:
        return np.zeros((0, 2), np.int64), np.zeros(0, np.int64)
    tail, head = _half_edges(f)
    keys, _, base = _edge_keys(tail, head)
    uniq, counts = np.unique(keys, return_counts=True)
    edges = np.stack([uniq // base, uniq % base], axis=1)
    return edges.astype(np.int64), counts.astype(np.int64)


def boundary_edges(faces: np.ndarray) -> np.ndarray:
    """Directed boundary edges, oriented as in their (only) face.

    Args:
        faces: (m, 3) int64 vertex indices.

    Returns:
        (b, 2) int64 rows ``(a, b)``: the edge runs ``a -> b`` in its face. The zero-length
        ``(a, a)`` side of a face with a repeated index is never a boundary edge.
    """
    f = _faces(faces)
    if f.shape[0] == 0:
        return np.zeros((0, 2), np.int64)
    tail, head = _half_edges(f)
    keys, _, _ = _edge_keys(tail, head)
    _, inverse, counts = np.unique(keys, return_inverse=True, return_counts=True)
    once = (counts[inverse] == 1) & (tail != head)  # a degenerate face's (a, a) is no edge
    return np.stack([tail[once], head[once]], axis=1).astype(np.int64)


def non_manifold_edges(faces: np.ndarray) -> np.ndarray:
    """(k, 2) int64 undirected edges ``(u, v)``, ``u < v``, shared by more than two faces."""
    edges, counts = edge_face_counts(faces)
    return edges[counts > 2]


def is_edge_manifold(faces: np.ndarray) -> bool:
    """True when no edge is shared by more than two faces (an empty mesh is manifold)."""
    _, counts = edge_face_counts(faces)
    return bool(np.all(counts <= 2))


def is_watertight(faces: np.ndarray) -> bool:
    """True when the mesh has faces and every edge is shared by exactly two faces."""
    _, counts = edge_face_counts(faces)
    return bool(counts.size) and bool(np.all(counts == 2))


def euler_characteristic(faces: np.ndarray, n_vertices: int | None = None) -> int:
    """V - E + F, with V the number of vertices referenced by a face (or ``n_vertices``).

    A closed genus-0 surface (a sphere) gives 2; a disc 1; a torus 0.
    """
    f = _faces(faces)
    edges, _ = edge_face_counts(f)
    v = int(np.unique(f).size) if n_vertices is None else int(n_vertices)
    return v - int(edges.shape[0]) + int(f.shape[0])


def non_manifold_vertices(faces: np.ndarray) -> np.ndarray:
    """Vertices whose incident faces do not form one edge-connected fan.

    A vertex is non-manifold when it lies on a non-manifold edge (more than two faces) or when
    its faces split into several fans that meet only at the vertex (a "bow tie").

    Args:
        faces: (m, 3) int64 vertex indices.

    Returns:
        (k,) int64 sorted vertex indices.
    """
    f = _faces(faces)
    if f.shape[0] == 0:
        return np.zeros(0, np.int64)
    g = edge_groups(f)
    first = g.order[g.start[g.count > 2]]  # a half-edge of each non-manifold edge
    bad_vertices = np.concatenate([g.tail[first], g.head[first]])
    pairs = np.unique(np.stack([f.reshape(-1), _fans(g)], axis=1), axis=0)
    verts, fans = np.unique(pairs[:, 0], return_counts=True)
    bowtie = verts[fans > 1]
    return np.unique(np.concatenate([bowtie, bad_vertices])).astype(np.int64)


def corner_fans(faces: np.ndarray) -> np.ndarray:
    """The fan of faces around a vertex that each corner belongs to.

    Corner ``3 f + k`` is vertex ``faces[f, k]`` in face ``f``. Two corners of a vertex share a
    fan when their faces are joined across manifold edges (exactly two faces) at the vertex,
    whatever the faces' orientation; a bow-tie vertex has corners in several fans.

    Args:
        faces: (m, 3) int64 vertex indices.

    Returns:
        (3m,) int64 fan labels (connected components of the corner graph; a label is unique
        to one vertex, as a fan never crosses to another vertex).
    """
    f = _faces(faces)
    if f.shape[0] == 0:
        return np.zeros(0, np.int64)
    return _fans(edge_groups(f))


def _fans(g: EdgeGroups) -> np.ndarray:
    """(3m,) int64 fan label per corner (:func:`corner_fans`) from the grouped half-edges."""
    m = len(g.tail) // 3
    # Manifold interior edges: the two half-edges are consecutive in sorted order.
    pair = g.start[g.count == 2]
    h1, h2 = g.order[pair], g.order[pair + 1]
    corner_tail = np.arange(3 * m, dtype=np.int64)  # corner of the tail vertex of half-edge i
    corner_head = (corner_tail // 3) * 3 + (corner_tail % 3 + 1) % 3
    same = g.tail[h1] == g.tail[h2]  # inconsistently oriented neighbours
    a1, b1 = corner_tail[h1], corner_head[h1]
    a2 = np.where(same, corner_tail[h2], corner_head[h2])
    b2 = np.where(same, corner_head[h2], corner_tail[h2])
    rows = np.concatenate([a1, b1])
    cols = np.concatenate([a2, b2])
    graph = sp.coo_matrix((np.ones(rows.size, np.int8), (rows, cols)), shape=(3 * m, 3 * m))
    _, labels = connected_components(graph, directed=False)
    return labels.astype(np.int64)


def vertex_adjacency(faces: np.ndarray, n_vertices: int) -> sp.csr_matrix:
    """Symmetric vertex adjacency of the mesh edges.

    Args:
        faces: (m, 3) int64 vertex indices, all < ``n_vertices``.
        n_vertices: number of vertices n.

    Returns:
        (n, n) ``scipy.sparse.csr_matrix`` of float64 with 1.0 where two vertices share an edge.
    """
    f = _faces(faces)
    tail, head = _half_edges(f)
    keep = tail != head
    rows = np.concatenate([tail[keep], head[keep]])
    cols = np.concatenate([head[keep], tail[keep]])
    adj = sp.coo_matrix((np.ones(rows.size), (rows, cols)), shape=(n_vertices, n_vertices)).tocsr()
    adj.data[:] = 1.0  # duplicates summed by the conversion
    return adj


def boundary_loops(faces: np.ndarray) -> list[np.ndarray]:
    """Closed boundary loops, each an ordered array of vertex indices (first not repeated).

    Loops follow the orientation of their faces (see the module docstring). Where two loops
    touch at a vertex, they are returned as two simple loops. Chains that do not close (only
    around non-manifold edges) are dropped. Loops are sorted by length, longest first.

    Args:
        faces: (m, 3) int64 vertex indices.

    Returns:
        list of (L,) int64 vertex index arrays, ``L >= 3``.

    Example:
        >>> [loop.tolist() for loop in boundary_loops(np.array([[0, 1, 2], [0, 2, 3]]))]
        [[0, 1, 2, 3]]
    """
    directed = boundary_edges(faces)
    if directed.shape[0] == 0:
        return []
    # Outgoing boundary edges per vertex, following the face orientation where consistent.
    order = np.argsort(directed[:, 0], kind="stable")
    tails = directed[order, 0]
    heads = directed[order, 1]
    uniq, first, cnt = np.unique(tails, return_index=True, return_counts=True)
    outgoing: dict[int, list[int]] = {
        int(v): heads[s : s + c].tolist() for v, s, c in zip(uniq, first, cnt, strict=True)
    }
    # Incoming edges are used only when orientation is inconsistent (a dead end otherwise).
    incoming: dict[int, list[int]] = {}
    for a, b in directed.tolist():
        incoming.setdefault(b, []).append(a)
    used: set[tuple[int, int]] = set()
    loops: list[np.ndarray] = []

    def next_vertex(v: int) -> int | None:
        for w in outgoing.get(v, ()):
            if (v, w) not in used:
                used.add((v, w))
                return w
        for w in incoming.get(v, ()):
            if (w, v) not in used:
                used.add((w, v))
                return w
        return None

    for a, b in directed.tolist():
        if (a, b) in used:
            continue
        used.add((a, b))
        path = [a, b]
        where = {a: 0, b: 1}
        while True:
            w = next_vertex(path[-1])
            if w is None:
                break  # open chain: dropped
            if w in where:
                cut = where[w]
                loop = path[cut:]
                if len(loop) >= 3:
                    loops.append(np.asarray(loop, dtype=np.int64))
                for v in loop[1:]:
                    del where[v]
                path = path[: cut + 1]
                if cut == 0:
                    break
                continue
            where[w] = len(path)
            path.append(w)
    loops.sort(key=lambda loop: -loop.size)
    return loops


def require_edit_mesh(faces: np.ndarray, *, operation: str) -> None:
    """Raise a clear error unless ``faces`` is a non-empty edge-manifold face array.

    Args:
        faces: (m, 3) int64 vertex indices.
        operation: the name of the editing step, used in the message.

    Raises:
        ValidationError: no faces.
        DegenerateGeometryError: edges shared by more than two faces.
    """
    f = _faces(faces)
    if f.shape[0] == 0:
        raise ValidationError(f"{operation} needs a mesh with faces, got an empty face list")
    bad = non_manifold_edges(f)
    if bad.shape[0]:
        u, v = (int(x) for x in bad[0])
        raise DegenerateGeometryError(
            f"{operation} needs an edge-manifold mesh: {bad.shape[0]} edges are shared by more "
            f"than two faces (first: vertices {u}-{v}); split or delete those faces first"
        )
