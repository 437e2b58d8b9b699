"""Quadric decimation (seed 000 section 3, "data reduction") with the deviation it costs.

The edge collapses are fast-simplification's quadric error metric (Garland and Heckbert 1997;
LIBRARIES.md: 82k -> 8k faces in 0.09 s). Colours and attributes of a kept vertex come from the
nearest original vertex (scipy ``cKDTree``); stored normals are recomputed on the new surface.
The deviation is measured both ways with
:func:`meshwright.evaluate.distances.point_to_mesh_distances`: from the original vertices to the
decimated surface and from the decimated vertices to the original surface; the larger maximum
is the (vertex-sampled) Hausdorff distance.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from meshwright.core.checks import check_positive
from meshwright.core.errors import DegenerateGeometryError, ValidationError
from meshwright.core.mesh import Mesh
from meshwright.evaluate.distances import distance_statistics, point_to_mesh_distances
from meshwright.surface.topology import require_edit_mesh

__all__ = ["DecimationReport", "decimate"]


@dataclass(frozen=True, eq=False)
class DecimationReport:
    """What :func:`decimate` did and what it cost.

    Attributes:
        n_faces_in / n_faces_out: face counts before and after.
        n_vertices_in / n_vertices_out: vertex counts before and after.
        deviation: statistics (``count, mean, rms, median, p95, max``, mesh unit) of the
            distances from the original vertices to the decimated surface.
        deviation_back: the same from the decimated vertices to the original surface.
    """

    n_faces_in: int
    n_faces_out: int
    n_vertices_in: int
    n_vertices_out: int
    deviation: dict[str, float]
    deviation_back: dict[str, float]

    @property
    def hausdorff(self) -> float:
        """Symmetric vertex-sampled Hausdorff distance, mesh unit."""
        return max(self.deviation["max"], self.deviation_back["max"])

    @property
    def face_ratio(self) -> float:
        """n_faces_out / n_faces_in."""
        return self.n_faces_out / self.n_faces_in

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary. The input mesh is the reference: ``to_reference`` are the
        distances from the decimated vertices to the input surface, ``from_reference`` from
        the input vertices to the decimated surface (RMS, mean, max each), ``hausdorff`` the
        larger maximum."""

        def stats(d: dict[str, float]) -> dict[str, float]:
            return {k: d[k] for k in ("rms", "mean", "max")}

        return {
            "n_faces_in": self.n_faces_in,
            "n_faces_out": self.n_faces_out,
            "n_vertices_in": self.n_vertices_in,
            "n_vertices_out": self.n_vertices_out,
            "face_ratio": self.face_ratio,
            "to_reference": stats(self.deviation_back),
            "from_reference": stats(self.deviation),
            "hausdorff": self.hausdorff,
        }


def decimate(
    mesh: Mesh,
    *,
    target_faces: int | None = None,
    ratio: float | None = None,
    aggressiveness: float = 7.0,
    preserve_border: bool = True,
) -> tuple[Mesh, DecimationReport]:
    """Reduce the face count by quadric edge collapses.

    Args:
        mesh: edge-manifold triangle mesh; vertices (n, 3) float64 in the mesh unit.
        target_faces: faces to keep (>= 1, below the current count). Give this or ``ratio``.
        ratio: fraction of the faces to keep, in (0, 1).
        aggressiveness: fast-simplification's ``agg`` (0 careful and slow, 10 fast and rough).
        preserve_border: never collapse an edge touching an open border (default). Measured on
            the bun000 range scan mesh at 20 % of the faces: max deviation 0.54 mm with it,
            9.5 mm without (borders pull in and small islands collapse).

    Returns:
        (mesh, report): a new Mesh (colours and vertex attributes from the nearest original
        vertex; stored normals recomputed on the decimated surface; UVs, texture and face
        attributes are dropped since the faces are new) and a :class:`DecimationReport`.

    Raises:
        ValidationError: empty mesh, both or neither of ``target_faces`` and ``ratio``, or
            values out of range.
        DegenerateGeometryError: non-manifold edges, or a decimation that removed every face.
    """
    import fast_simplification

    require_edit_mesh(mesh.faces, operation="decimate")
    if (target_faces is None) == (ratio is None):
        raise ValidationError("give exactly one of `target_faces` and `ratio`")
    if target_faces is not None:
        if int(target_faces) != target_faces or not 1 <= target_faces < mesh.n_faces:
            raise ValidationError(
                f"`target_faces` must be an integer in [1, {mesh.n_faces - 1}] "
                f"(the mesh has {mesh.n_faces} faces), got {target_faces!r}"
            )
        reduction = 1.0 - int(target_faces) / mesh.n_faces
    else:
        r = check_positive(float(ratio) if ratio is not None else 0.0, "ratio")
        if r >= 1:
            raise ValidationError(f"`ratio` must be in (0, 1), got {ratio!r}")
        reduction = 1.0 - r
    agg = float(aggressiveness)
    if not 0 <= agg <= 10:
        raise ValidationError(f"`aggressiveness` must be in [0, 10], got {aggressiveness!r}")
    points, faces = fast_simplification.simplify(
        np.array(mesh.vertices),
        np.array(mesh.faces, dtype=np.int32),
        target_reduction=reduction,
        agg=agg,
        preserve_border=preserve_border,
    )
    points = np.asarray(points, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if faces.shape[0] == 0:
        raise DegenerateGeometryError(
            "decimation removed every face; ask for more faces (`target_faces` / `ratio`)"
        )
    used = np.unique(faces)
    if used.size < points.shape[0]:  # drop vertices no face uses
        remap = np.full(points.shape[0], -1, dtype=np.int64)
        remap[used] = np.arange(used.size)
        points, faces = points[used], remap[faces]
    _, nearest = cKDTree(mesh.vertices).query(points)
    out = Mesh(
        points,
        faces,
        vertex_colors=None if mesh.vertex_colors is None else mesh.vertex_colors[nearest],
        vertex_normals=None,
        vertex_attributes={k: np.asarray(a)[nearest] for k, a in mesh.vertex_attributes.items()},
        unit=mesh.unit,
        meta=mesh.meta,
    )
    if mesh.vertex_normals is not None:
        out = out.replace(vertex_normals=out.computed_vertex_normals())
    report = DecimationReport(
        mesh.n_faces,
        out.n_faces,
        mesh.n_vertices,
        out.n_vertices,
        distance_statistics(point_to_mesh_distances(mesh.vertices, out)),
        distance_statistics(point_to_mesh_distances(out.vertices, mesh)),
    )
    return out, report
