"""Isotropic remeshing to raise triangle quality (seed 003's minimum-angle reliability).

The remeshing itself is pymeshlab's ``meshing_isotropic_explicit_remeshing`` (vcglib's
explicit isotropic remesher: edge split, collapse, flip, tangential smoothing and reprojection
onto the input surface, with crease edges above a feature angle kept). Written here: only the
conversion ``Mesh`` <-> ``pymeshlab.Mesh``, the transfer of colours and attributes (nearest
original vertex / face, scipy ``cKDTree``), and the before/after report built from
:mod:`meshwright.surface.quality` and :mod:`meshwright.surface.deviation`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from meshwright.core.checks import check_positive
from meshwright.core.errors import DegenerateGeometryError, ValidationError
from meshwright.core.mesh import Mesh
from meshwright.surface.deviation import DeviationReport, mesh_deviation
from meshwright.surface.quality import corner_angles, min_angle_reliability
from meshwright.surface.topology import edge_face_counts, require_edit_mesh


@dataclass(frozen=True)
class RemeshResult:
    """An isotropically remeshed mesh and what the remeshing changed.

    Attributes:
        mesh: the new mesh (colours and attributes from the nearest input vertex / face).
        target_edge: target edge length used, in the mesh's unit.
        iterations: remeshing iterations run.
        feature_angle_deg: dihedral angle above which edges were kept as creases, degrees.
        n_faces_before, n_faces_after: face counts.
        reliability_before, reliability_after: seed 003 eq. 14 at ``angle_threshold_deg``.
        angle_threshold_deg: the eq. 14 threshold, degrees.
        min_angle_deg_before, min_angle_deg_after: median per-triangle minimum angle, degrees.
        deviation: distances between the new mesh and the input, both directions:
            ``to_reference`` (new vertices -> input surface) and ``from_reference`` (input
            vertices -> new surface), and their Hausdorff distance.
        dropped: fields that could not follow the new vertices (``uvs``, ``texture``).
    """

    mesh: Mesh
    target_edge: float
    iterations: int
    feature_angle_deg: float
    n_faces_before: int
    n_faces_after: int
    reliability_before: float
    reliability_after: float
    angle_threshold_deg: float
    min_angle_deg_before: float
    min_angle_deg_after: float
    deviation: DeviationReport
    dropped: tuple[str, ...] = ()

    def to_metrics(self) -> dict[str, Any]:
        """JSON-ready dict; lengths are plain numbers in ``unit``."""
        return {
            "unit": self.mesh.unit,
            "target_edge": self.target_edge,
            "iterations": self.iterations,
            "feature_angle_deg": self.feature_angle_deg,
            "n_faces_before": self.n_faces_before,
            "n_faces_after": self.n_faces_after,
            "reliability_before": self.reliability_before,
            "reliability_after": self.reliability_after,
            "angle_threshold_deg": self.angle_threshold_deg,
            "min_angle_deg_before": self.min_angle_deg_before,
            "min_angle_deg_after": self.min_angle_deg_after,
            **self.deviation.flat_metrics("deviation"),
            "deviation": self.deviation.to_metrics(),
            "dropped": list(self.dropped),
        }


#: Default largest number of output faces: about 4 minutes of remeshing (10 iterations) and
#: 3.5 GB on a 2-core machine (measured ~45 us and ~700 B per output face).
MAX_FACES = 5_000_000
#: Peak memory per output face (vcglib's mesh, the numpy copies, the before/after report),
#: measured 530-740 B on spheres of 0.3-1.3M output faces, with a margin.
BYTES_PER_FACE = 900
#: The remesher overshoots the area estimate by ~13 % (measured on spheres).
_FACE_OVERSHOOT = 1.2


def estimate_face_count(mesh: Mesh, target_edge: float) -> int:
    """Faces an isotropic remesh to ``target_edge`` gives, about: the surface area over the
    area of an equilateral triangle of that edge, ``A / (sqrt(3) / 4 * edge^2)``, plus the
    remesher's overshoot (~13 %)."""
    area = float(mesh.face_areas().sum())
    tile = math.sqrt(3) / 4 * float(target_edge) ** 2
    faces = _FACE_OVERSHOOT * area / tile if tile > 0 else math.inf
    return math.ceil(faces) if faces < 1e18 else 10**18


def check_remesh_size(
    mesh: Mesh,
    target_edge: float,
    *,
    max_faces: int | None = MAX_FACES,
    option: str = "`target_edge`",
    limit_option: str = "`max_faces`",
) -> int:
    """Refuse a target edge whose output would exceed ``max_faces`` or the memory budget.

    Args:
        mesh: the input mesh.
        target_edge: wanted edge length, mesh unit.
        max_faces: largest output face count (None: only the memory budget limits).
        option, limit_option: the names of the edge and face-limit options in the messages
            (``"--target-edge"`` and ``"--max-faces"`` in the CLI).

    Returns:
        the estimated output face count.

    Raises:
        ResourceError: the estimate exceeds ``max_faces`` or the memory budget
            (:func:`meshwright.core.resources.check_memory`); the message names the smallest
            target edge that fits.
    """
    from meshwright.core.errors import ResourceError
    from meshwright.core.resources import check_memory, max_elements

    faces = estimate_face_count(mesh, target_edge)
    area = float(mesh.face_areas().sum())
    unit = f" {mesh.unit}" if mesh.unit else ""
    fits = max_elements(BYTES_PER_FACE)
    limit = fits if max_faces is None else min(int(max_faces), fits)
    smallest = math.sqrt(_FACE_OVERSHOOT * area / (math.sqrt(3) / 4 * max(limit, 1)))
    mean_edge = mean_edge_length(mesh)
    advice = (
        f"use {option} of at least {smallest:.4g}{unit} (the input's mean edge is "
        f"{mean_edge:.4g}{unit}, {mesh.n_faces:,} faces)"
    )
    shown = f"{option} {target_edge:.4g}{unit}"
    check_memory(
        faces * BYTES_PER_FACE,
        option=shown,
        what=f"about {faces:,} remeshed faces",
        advice=advice,
    )
    if max_faces is not None and faces > max_faces:
        raise ResourceError(
            f"{shown} would make about {faces:,} faces (surface area {area:.4g}{unit}"
            f"{'²' if unit else ''}), more than the limit of {int(max_faces):,} (set with "
            f"{limit_option}); {advice}"
        )
    return faces


def mean_edge_length(mesh: Mesh) -> float:
    """Mean length of the unique edges of ``mesh``, in its unit.

    Args:
        mesh: triangle mesh with at least one face.

    Returns:
        the mean edge length (float, mesh unit).
    """
    if mesh.n_faces == 0:
        raise ValidationError("`mesh` has no faces, so no edges to measure")
    edges, _ = edge_face_counts(mesh.faces)
    v = mesh.vertices
    return float(np.linalg.norm(v[edges[:, 1]] - v[edges[:, 0]], axis=1).mean())


def _transfer(source: Mesh, vertices: np.ndarray, faces: np.ndarray) -> dict[str, Any]:
    """Colours and attributes for the new vertices / faces, from the nearest old ones."""
    fields: dict[str, Any] = {}
    if source.vertex_colors is not None or source.vertex_attributes:
        _, nearest = cKDTree(source.vertices).query(vertices, k=1)
        if source.vertex_colors is not None:
            fields["vertex_colors"] = np.asarray(source.vertex_colors)[nearest]
        fields["vertex_attributes"] = {
            name: np.asarray(arr)[nearest] for name, arr in source.vertex_attributes.items()
        }
    if source.face_attributes:
        old_centres = source.triangles().mean(axis=1)
        new_centres = vertices[faces].mean(axis=1)
        _, nearest_face = cKDTree(old_centres).query(new_centres, k=1)
        fields["face_attributes"] = {
            name: np.asarray(arr)[nearest_face] for name, arr in source.face_attributes.items()
        }
    return fields


def isotropic_remesh(
    mesh: Mesh,
    *,
    target_edge: float | None = None,
    iterations: int = 10,
    feature_angle_deg: float = 30.0,
    max_surface_distance: float | None = None,
    angle_threshold: float = math.pi / 6,
    max_faces: int | None = MAX_FACES,
) -> RemeshResult:
    """Remesh into near-equilateral triangles of a target edge length (pymeshlab / vcglib).

    Args:
        mesh: edge-manifold triangle mesh; vertices (n, 3) float64 in its unit. Boundary edges
            are kept as creases by the remesher, so open borders stay in place.
        target_edge: wanted edge length in the mesh's unit; default the input's mean edge length.
        iterations: remeshing passes (split, collapse, flip, smooth, reproject), >= 1.
        feature_angle_deg: edges whose dihedral angle exceeds this (degrees, 0-180) are creases
            and are not smoothed away.
        max_surface_distance: largest allowed distance of a changed region from the input
            surface, mesh unit; default pymeshlab's, 1 % of the bounding-box diagonal.
        angle_threshold: radians, eq. 14 threshold for the before/after reliability.
        max_faces: refuse (before any work) a target edge whose estimated output
            (:func:`estimate_face_count`) exceeds this many faces; None: only the memory
            budget limits.

    Returns:
        RemeshResult; its ``mesh`` keeps unit and meta, gets vertex colours / attributes from
        the nearest input vertex, face attributes from the nearest input face, and recomputed
        normals if the input had normals. UVs and texture cannot follow and are dropped.

    Raises:
        ValidationError: no faces, bad options.
        DegenerateGeometryError: non-manifold edges, or the remesher produced no faces.
        ResourceError: the output would exceed ``max_faces`` or the memory budget.
    """
    import pymeshlab

    if not isinstance(mesh, Mesh):
        raise ValidationError(f"`mesh` must be a Mesh, got {type(mesh).__name__}")
    require_edit_mesh(mesh.faces, operation="isotropic remeshing")
    if isinstance(iterations, bool) or not isinstance(iterations, int | np.integer):
        raise ValidationError(f"`iterations` must be an integer >= 1, got {iterations!r}")
    if iterations < 1:
        raise ValidationError(f"`iterations` must be >= 1, got {iterations}")
    feature = float(feature_angle_deg)
    if not 0.0 <= feature <= 180.0:
        raise ValidationError(f"`feature_angle_deg` must be in [0, 180] degrees, got {feature}")
    length = (
        mean_edge_length(mesh)
        if target_edge is None
        else check_positive(target_edge, "target_edge")
    )
    if not math.isfinite(length) or length <= 0:
        raise DegenerateGeometryError("the mesh's edges all have zero length: nothing to remesh")
    if max_faces is not None and (isinstance(max_faces, bool) or int(max_faces) < 1):
        raise ValidationError(f"`max_faces` must be a positive integer or None, got {max_faces!r}")
    check_remesh_size(mesh, length, max_faces=max_faces)
    reliability_before = min_angle_reliability(mesh, angle_threshold=angle_threshold)

    ms = pymeshlab.MeshSet()
    ms.add_mesh(
        pymeshlab.Mesh(
            vertex_matrix=np.ascontiguousarray(mesh.vertices, dtype=np.float64),
            face_matrix=np.ascontiguousarray(mesh.faces, dtype=np.int32),
        )
    )
    options: dict[str, Any] = {
        "iterations": int(iterations),
        "targetlen": pymeshlab.PureValue(length),
        "featuredeg": feature,
    }
    if max_surface_distance is not None:
        options["checksurfdist"] = True
        options["maxsurfdist"] = pymeshlab.PureValue(
            check_positive(max_surface_distance, "max_surface_distance")
        )
    try:
        ms.meshing_isotropic_explicit_remeshing(**options)
    except pymeshlab.PyMeshLabException as exc:
        raise DegenerateGeometryError(f"isotropic remeshing failed: {exc}") from None
    out = ms.current_mesh()
    vertices = np.array(out.vertex_matrix(), dtype=np.float64)
    faces = np.array(out.face_matrix(), dtype=np.int64)
    if faces.shape[0] == 0:
        raise DegenerateGeometryError(
            f"isotropic remeshing left no faces (target edge {length:g}): "
            "choose a target edge shorter than the mesh"
        )
    fields = _transfer(mesh, vertices, faces)
    new = Mesh(vertices, faces, unit=mesh.unit, meta=dict(mesh.meta), **fields)
    if mesh.vertex_normals is not None:
        new = new.replace(vertex_normals=new.computed_vertex_normals())
    dropped = tuple(name for name in ("uvs", "texture") if getattr(mesh, name) is not None)
    before_min = np.degrees(corner_angles(mesh.vertices, mesh.faces).min(axis=1))
    after_min = np.degrees(corner_angles(vertices, faces).min(axis=1))
    return RemeshResult(
        mesh=new,
        target_edge=length,
        iterations=int(iterations),
        feature_angle_deg=feature,
        n_faces_before=mesh.n_faces,
        n_faces_after=new.n_faces,
        reliability_before=reliability_before,
        reliability_after=min_angle_reliability(new, angle_threshold=angle_threshold),
        angle_threshold_deg=math.degrees(angle_threshold),
        min_angle_deg_before=float(np.median(before_min)),
        min_angle_deg_after=float(np.median(after_min)),
        deviation=mesh_deviation(new, mesh),
        dropped=dropped,
    )
