"""surface: meshing strategies, editing, NURBS and quality measures.

Meshing: 2.5D Delaunay over a projection plane (:mod:`.delaunay`, ``triangle``), with triangle
filters (:mod:`.triangle_filters`) and breaklines (:mod:`.breaklines`); organised-grid meshes
(:mod:`.grid_mesh`, :mod:`.depth_grid`); regular resampling (:mod:`.resample`); two-step
adaptive meshing (:mod:`.adaptive`); seed 004's nodal grid (:mod:`.nodal`); screened Poisson
(:mod:`.poisson`), ball pivoting (:mod:`.ball_pivoting`), marching cubes (:mod:`.implicit`).
Editing: holes, spikes, smoothing, decimation, isotropic remeshing. NURBS (seed 004:
least squares + Levenberg-Marquardt, :mod:`.bspline`, :mod:`.nurbs`). Structure: topology,
quality (seed 003 Table II, eq. 14) and deviation.
"""

from meshwright.surface.adaptive import AdaptiveIteration, AdaptiveStats, adaptive_mesh
from meshwright.surface.ball_pivoting import ball_pivoting_mesh
from meshwright.surface.breaklines import constrained_delaunay_25d, polylines_from_cloud
from meshwright.surface.bspline import (
    NurbsSurface,
    evaluate,
    evaluate_derivatives,
    read_surface_json,
    sample_mesh,
    write_surface_json,
)
from meshwright.surface.decimate import DecimationReport, decimate
from meshwright.surface.delaunay import ProjectionPlane, delaunay_25d, projection_plane
from meshwright.surface.depth_grid import depth_frame_to_mesh
from meshwright.surface.deviation import DeviationReport, mesh_deviation, sample_surface_points
from meshwright.surface.grid_mesh import cloud_to_grid, organised_grid_mesh
from meshwright.surface.holes import Hole, HoleFillReport, fill_holes
from meshwright.surface.implicit import ImplicitGrid, marching_cubes, mesh_implicit, sample_implicit
from meshwright.surface.nodal import NodalStats, nodal_grid_mesh
from meshwright.surface.nurbs import fit_bspline, optimize_nurbs
from meshwright.surface.nurbs_fit import NurbsFit, fit_nurbs
from meshwright.surface.poisson import PoissonInfo, poisson_mesh
from meshwright.surface.quality import QualityReport, mesh_quality, min_angle_reliability
from meshwright.surface.remesh import RemeshResult, isotropic_remesh
from meshwright.surface.resample import ResampleStats, resample_mesh
from meshwright.surface.smoothing import SmoothingReport, smooth_mesh
from meshwright.surface.spikes import SpikeReport, remove_spikes
from meshwright.surface.topology import (
    boundary_loops,
    edge_face_counts,
    euler_characteristic,
    is_edge_manifold,
    is_watertight,
    non_manifold_vertices,
)
from meshwright.surface.triangle_filters import (
    FilterResult,
    filter_max_edge,
    filter_normal_angle,
    filter_view_angle,
    remove_unused_vertices,
)

__all__ = [
    "AdaptiveIteration",
    "AdaptiveStats",
    "DecimationReport",
    "DeviationReport",
    "FilterResult",
    "Hole",
    "HoleFillReport",
    "ImplicitGrid",
    "NodalStats",
    "NurbsFit",
    "NurbsSurface",
    "PoissonInfo",
    "ProjectionPlane",
    "QualityReport",
    "RemeshResult",
    "ResampleStats",
    "SmoothingReport",
    "SpikeReport",
    "adaptive_mesh",
    "ball_pivoting_mesh",
    "boundary_loops",
    "cloud_to_grid",
    "constrained_delaunay_25d",
    "decimate",
    "delaunay_25d",
    "depth_frame_to_mesh",
    "edge_face_counts",
    "euler_characteristic",
    "evaluate",
    "evaluate_derivatives",
    "fill_holes",
    "filter_max_edge",
    "filter_normal_angle",
    "filter_view_angle",
    "fit_bspline",
    "fit_nurbs",
    "is_edge_manifold",
    "is_watertight",
    "isotropic_remesh",
    "marching_cubes",
    "mesh_deviation",
    "mesh_implicit",
    "mesh_quality",
    "min_angle_reliability",
    "nodal_grid_mesh",
    "non_manifold_vertices",
    "optimize_nurbs",
    "organised_grid_mesh",
    "poisson_mesh",
    "polylines_from_cloud",
    "projection_plane",
    "read_surface_json",
    "remove_spikes",
    "remove_unused_vertices",
    "resample_mesh",
    "sample_implicit",
    "sample_mesh",
    "sample_surface_points",
    "smooth_mesh",
    "write_surface_json",
]
