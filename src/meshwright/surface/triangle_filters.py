"""Triangle filters for meshes made from scans: long edges, grazing normals, grazing views.

- **Long edges** (seed 003): a triangle with an edge longer than a threshold bridges a gap
  between surfaces (a jump at an occluding contour, a hole) rather than sampling one.
- **Normal angle** (seed 001, the chair): after a 2.5D triangulation, triangles whose normal is
  near-perpendicular to the sensor's viewing direction are the walls drawn across depth jumps;
  remove triangles whose normal makes more than ``max_angle`` with the direction.
- **View angle**: the same with the direction from each triangle to a viewpoint (a sensor that
  is near the object, where one direction does not fit all triangles).

Each filter returns a :class:`FilterResult`: the new mesh, the (m,) kept-face mask against the
input's faces and the count removed. Masks alone come from the ``*_mask`` functions, which
:func:`meshwright.surface.delaunay.delaunay_25d` combines before a single :func:`keep_faces`.
Written by hand: one numba loop over the faces computes every criterion (the corner gathers
dominate, so numpy's separate passes were 5-10x slower); trimesh and Open3D offer
``update_faces``/``remove_triangles_by_mask`` but not these criteria, and converting to them
and back would cost more than the filter.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from meshwright.core.checks import check_array, check_positive
from meshwright.core.errors import ValidationError
from meshwright.core.mesh import Mesh

__all__ = [
    "FilterResult",
    "combined_mask",
    "edge_lengths",
    "filter_max_edge",
    "filter_normal_angle",
    "filter_view_angle",
    "keep_faces",
    "max_edge_mask",
    "normal_angle_mask",
    "remove_unused_vertices",
    "view_angle_mask",
]


@dataclass(frozen=True, eq=False)
class FilterResult:
    """The result of a triangle filter.

    Attributes:
        mesh: the filtered mesh (unused vertices removed unless asked otherwise).
        kept: (m,) bool, True for the input faces that were kept.
        n_removed: number of faces removed.
    """

    mesh: Mesh
    kept: np.ndarray
    n_removed: int


_KEPT, _BY_EDGE, _BY_NORMAL, _BY_VIEW, _DEGENERATE = 0, 1, 2, 3, 4
#: Sine of the largest angle below which a face counts as degenerate (a rounding sliver).
DEGENERATE_SINE = 1e-10


@numba.njit(cache=True)
def _face_codes(
    v: np.ndarray,
    f: np.ndarray,
    max_edge_sq: float,
    direction: np.ndarray,
    cos_normal: float,
    eye: np.ndarray,
    cos_view: float,
    two_sided: bool,
    min_sine: float,
) -> np.ndarray:  # pragma: no cover - compiled; covered through the mask functions
    """(m,) int8 per face: 0 kept, else the first filter that removes it (4 degenerate, then
    1 edge, 2 normal, 3 view). A filter is off when its limit is inf (edge) / -inf (angles) /
    0 (degenerate). One pass, the nine corner coordinates loaded once per face."""
    m = f.shape[0]
    out = np.zeros(m, dtype=np.int8)
    use_normal = cos_normal > -np.inf
    use_view = cos_view > -np.inf
    for i in range(m):
        a, b, c = f[i, 0], f[i, 1], f[i, 2]
        ax, ay, az = v[a, 0], v[a, 1], v[a, 2]
        ux, uy, uz = v[b, 0] - ax, v[b, 1] - ay, v[b, 2] - az
        wx, wy, wz = v[c, 0] - ax, v[c, 1] - ay, v[c, 2] - az
        if min_sine > 0.0:
            dx, dy, dz = wx - ux, wy - uy, wz - uz
            longest = max(
                ux * ux + uy * uy + uz * uz,
                wx * wx + wy * wy + wz * wz,
                dx * dx + dy * dy + dz * dz,
            )
            nx, ny, nz = uy * wz - uz * wy, uz * wx - ux * wz, ux * wy - uy * wx
            if np.sqrt(nx * nx + ny * ny + nz * nz) <= min_sine * longest:
                out[i] = 4
                continue
        if max_edge_sq < np.inf:
            e0 = ux * ux + uy * uy + uz * uz
            e2 = wx * wx + wy * wy + wz * wz
            dx, dy, dz = wx - ux, wy - uy, wz - uz
            e1 = dx * dx + dy * dy + dz * dz
            if e0 > max_edge_sq or e1 > max_edge_sq or e2 > max_edge_sq:
                out[i] = 1
                continue
        if not (use_normal or use_view):
            continue
        nx, ny, nz = uy * wz - uz * wy, uz * wx - ux * wz, ux * wy - uy * wx
        nn = np.sqrt(nx * nx + ny * ny + nz * nz)
        if use_normal:
            cos = (nx * direction[0] + ny * direction[1] + nz * direction[2]) / nn if nn else 0.0
            if nn == 0.0 or (abs(cos) if two_sided else cos) < cos_normal:
                out[i] = 2
                continue
        if use_view:
            rx = eye[0] - (3.0 * ax + ux + wx) / 3.0
            ry = eye[1] - (3.0 * ay + uy + wy) / 3.0
            rz = eye[2] - (3.0 * az + uz + wz) / 3.0
            rr = np.sqrt(rx * rx + ry * ry + rz * rz)
            den = nn * rr
            cos = (nx * rx + ny * ry + nz * rz) / den if den else 0.0
            if den == 0.0 or (abs(cos) if two_sided else cos) < cos_view:
                out[i] = 3
    return out


def edge_lengths(mesh: Mesh) -> np.ndarray:
    """(m, 3) float64 edge lengths of each face (edges v0-v1, v1-v2, v2-v0), mesh unit."""
    v, f = mesh.vertices, mesh.faces
    p = [np.take(v, f[:, k], axis=0) for k in range(3)]
    out = np.empty((len(f), 3))
    for k in range(3):
        d = p[(k + 1) % 3] - p[k]
        out[:, k] = np.sqrt(np.einsum("ij,ij->i", d, d))
    return out


def _angle_limit(max_angle: float | None, name: str) -> float:
    """cos of the limit (with a 1e-12 allowance for rounding), -inf when off."""
    if max_angle is None:
        return -np.inf
    a = check_positive(max_angle, name)
    if a > 180.0:
        raise ValidationError(f"`{name}` is in degrees and must be in (0, 180], got {max_angle}")
    return float(np.cos(np.radians(a))) - 1e-12


def _unit_direction(direction: np.ndarray | None) -> np.ndarray:
    if direction is None:
        return np.zeros(3)
    d = check_array(direction, "direction", shape=(3,), dtype=np.float64)
    length = float(np.linalg.norm(d))
    if length == 0.0:
        raise ValidationError("`direction` must be a non-zero 3-vector")
    return np.asarray(d / length)


def _codes(
    mesh: Mesh,
    *,
    max_edge: float | None = None,
    direction: np.ndarray | None = None,
    max_normal_angle: float | None = None,
    viewpoint: np.ndarray | None = None,
    max_view_angle: float | None = None,
    two_sided: bool = True,
    drop_degenerate: bool = False,
) -> np.ndarray:
    if (max_normal_angle is None) != (direction is None):
        raise ValidationError("`max_normal_angle` and `direction` go together")
    if (max_view_angle is None) != (viewpoint is None):
        raise ValidationError("`max_view_angle` needs `viewpoint` (the sensor position)")
    edge_sq = np.inf if max_edge is None else check_positive(max_edge, "max_edge") ** 2
    eye = (
        np.zeros(3)
        if viewpoint is None
        else check_array(viewpoint, "viewpoint", shape=(3,), dtype=np.float64)
    )
    if mesh.n_faces == 0:
        return np.zeros(0, dtype=np.int8)
    return np.asarray(
        _face_codes(
            np.ascontiguousarray(mesh.vertices),
            np.ascontiguousarray(mesh.faces),
            float(edge_sq),
            _unit_direction(direction),
            _angle_limit(max_normal_angle, "max_normal_angle"),
            np.ascontiguousarray(eye),
            _angle_limit(max_view_angle, "max_view_angle"),
            bool(two_sided),
            DEGENERATE_SINE if drop_degenerate else 0.0,
        )
    )


def max_edge_mask(mesh: Mesh, max_edge: float) -> np.ndarray:
    """(m,) bool: True for faces whose longest edge is <= ``max_edge`` (mesh unit, > 0)."""
    return _codes(mesh, max_edge=max_edge) == _KEPT


def normal_angle_mask(
    mesh: Mesh, direction: np.ndarray, max_angle: float, *, two_sided: bool = True
) -> np.ndarray:
    """(m,) bool: True for faces whose normal is within ``max_angle`` of ``direction``.

    Args:
        mesh: the mesh.
        direction: (3,) float64, e.g. the direction towards the sensor; any length but zero.
        max_angle: degrees in (0, 180]; 80 removes the near-vertical walls of a 2.5D mesh.
        two_sided: compare with the angle to the line (normal or its reverse), so the winding
            does not matter; False compares with ``direction`` itself (back faces go).

    Degenerate (zero-area) faces have no normal and are removed.
    """
    codes = _codes(mesh, direction=direction, max_normal_angle=max_angle, two_sided=two_sided)
    return codes == _KEPT


def view_angle_mask(
    mesh: Mesh, viewpoint: np.ndarray, max_angle: float, *, two_sided: bool = True
) -> np.ndarray:
    """(m,) bool: True for faces seen from ``viewpoint`` within ``max_angle`` of their normal.

    Args:
        mesh: the mesh.
        viewpoint: (3,) float64 sensor position, mesh unit.
        max_angle: degrees in (0, 180], between each face normal and the ray from the face
            centroid to ``viewpoint``.
        two_sided: ignore the winding (see :func:`normal_angle_mask`).

    Degenerate (zero-area) faces are removed.
    """
    codes = _codes(mesh, viewpoint=viewpoint, max_view_angle=max_angle, two_sided=two_sided)
    return codes == _KEPT


def combined_mask(
    mesh: Mesh,
    *,
    max_edge: float | None = None,
    direction: np.ndarray | None = None,
    max_normal_angle: float | None = None,
    viewpoint: np.ndarray | None = None,
    max_view_angle: float | None = None,
    two_sided: bool = True,
    drop_degenerate: bool = False,
) -> tuple[np.ndarray, dict[str, int]]:
    """Several filters in one pass over the faces (a numba loop: 0.1 s for 878k faces).

    Args:
        mesh: the mesh.
        max_edge: see :func:`max_edge_mask` (mesh unit), or None.
        direction, max_normal_angle: see :func:`normal_angle_mask` (degrees), or None.
        viewpoint, max_view_angle: see :func:`view_angle_mask` (degrees), or None.
        two_sided: ignore the winding in the angle filters.
        drop_degenerate: also remove faces whose largest angle has a sine below
            ``DEGENERATE_SINE`` (zero-area slivers that rounding can leave in a projection),
            counted first as ``removed_degenerate``.

    Returns:
        (m,) bool kept-face mask and the faces each filter removed, applied in this order:
        ``removed_degenerate`` (with ``drop_degenerate``), ``removed_max_edge``,
        ``removed_normal_angle``, ``removed_view_angle``.
    """
    codes = _codes(
        mesh,
        max_edge=max_edge,
        direction=direction,
        max_normal_angle=max_normal_angle,
        viewpoint=viewpoint,
        max_view_angle=max_view_angle,
        two_sided=two_sided,
        drop_degenerate=drop_degenerate,
    )
    counts = np.bincount(codes, minlength=5)
    removed = {
        "removed_max_edge": int(counts[_BY_EDGE]),
        "removed_normal_angle": int(counts[_BY_NORMAL]),
        "removed_view_angle": int(counts[_BY_VIEW]),
    }
    if drop_degenerate:
        removed = {"removed_degenerate": int(counts[_DEGENERATE]), **removed}
    return codes == _KEPT, removed


def keep_faces(mesh: Mesh, kept: np.ndarray, *, remove_unused: bool = True) -> Mesh:
    """The mesh with only the faces where ``kept`` (m,) bool is True.

    Per-face data (uvs, face attributes) follow the faces; with ``remove_unused`` the vertices
    no kept face uses are dropped and per-vertex data follow (see
    :func:`remove_unused_vertices`). The input is not changed.
    """
    mask = check_array(kept, "kept", shape=(mesh.n_faces,), dtype=bool)
    out = mesh.replace(
        faces=mesh.faces[mask],
        uvs=None if mesh.uvs is None else mesh.uvs[mask],
        face_attributes={k: v[mask] for k, v in mesh.face_attributes.items()},
    )
    return remove_unused_vertices(out)[0] if remove_unused else out


def remove_unused_vertices(mesh: Mesh) -> tuple[Mesh, np.ndarray]:
    """Drop the vertices no face uses, in O(n + m).

    Returns:
        the new mesh (colours, normals and vertex attributes follow the vertices, faces are
        re-indexed) and (k,) int64 indices of the kept vertices into the input's vertices.
    """
    used = np.zeros(mesh.n_vertices, dtype=bool)
    used[mesh.faces.ravel()] = True
    index = np.flatnonzero(used)
    if len(index) == mesh.n_vertices:
        return mesh, index
    new_of_old = np.cumsum(used) - 1
    return (
        mesh.replace(
            vertices=mesh.vertices[index],
            faces=new_of_old[mesh.faces],
            vertex_colors=None if mesh.vertex_colors is None else mesh.vertex_colors[index],
            vertex_normals=None if mesh.vertex_normals is None else mesh.vertex_normals[index],
            vertex_attributes={k: v[index] for k, v in mesh.vertex_attributes.items()},
        ),
        index,
    )


def _result(mesh: Mesh, kept: np.ndarray, remove_unused: bool) -> FilterResult:
    return FilterResult(
        keep_faces(mesh, kept, remove_unused=remove_unused), kept, int((~kept).sum())
    )


def filter_max_edge(mesh: Mesh, max_edge: float, *, remove_unused: bool = True) -> FilterResult:
    """Remove faces with an edge longer than ``max_edge`` (mesh unit; seed 003's threshold).

    Returns:
        FilterResult: the mesh, the (m,) kept-face mask and the count removed.
    """
    return _result(mesh, max_edge_mask(mesh, max_edge), remove_unused)


def filter_normal_angle(
    mesh: Mesh,
    direction: np.ndarray,
    max_angle: float,
    *,
    two_sided: bool = True,
    remove_unused: bool = True,
) -> FilterResult:
    """Remove faces whose normal is more than ``max_angle`` degrees from ``direction`` (3,)
    (seed 001: triangles near-perpendicular to the sensor's view). See
    :func:`normal_angle_mask`."""
    return _result(
        mesh, normal_angle_mask(mesh, direction, max_angle, two_sided=two_sided), remove_unused
    )


def filter_view_angle(
    mesh: Mesh,
    viewpoint: np.ndarray,
    max_angle: float,
    *,
    two_sided: bool = True,
    remove_unused: bool = True,
) -> FilterResult:
    """Remove faces seen from ``viewpoint`` (3,) (mesh unit) at more than ``max_angle``
    degrees from their normal. See :func:`view_angle_mask`."""
    return _result(
        mesh, view_angle_mask(mesh, viewpoint, max_angle, two_sided=two_sided), remove_unused
    )
