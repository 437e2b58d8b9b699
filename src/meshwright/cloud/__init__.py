"""cloud: point cloud processing (seeds 000 section 2, 001 3.3-3.5, 003).

Selection (:mod:`.selection`), transforms and scaling (:mod:`.transforms`), down-sampling
(:mod:`.downsample`), outliers (:mod:`.outliers`), normals (:mod:`.normals`), FPFH features
(:mod:`.features`), segmentation (:mod:`.segmentation`), merging (:mod:`.merge`), fitting of
geometric elements (:mod:`.fitting`, :mod:`.fitting_ransac`), cross-sections (:mod:`.sections`),
registration (:mod:`.icp`, :mod:`.global_registration`, :mod:`.multiscan`).
"""

from meshwright.cloud.downsample import (
    farthest_point_downsample,
    grid_downsample,
    random_downsample,
    voxel_downsample,
)
from meshwright.cloud.features import fpfh
from meshwright.cloud.fitting import (
    CircleFit,
    CylinderFit,
    FitResult,
    LineFit,
    PlaneFit,
    SphereFit,
    fit_circle,
    fit_cylinder,
    fit_line,
    fit_plane,
    fit_shape,
    fit_sphere,
)
from meshwright.cloud.fitting_ransac import (
    RansacFit,
    ransac_circle,
    ransac_cylinder,
    ransac_line,
    ransac_plane,
    ransac_sphere,
)
from meshwright.cloud.global_registration import register_global
from meshwright.cloud.icp import AlignmentCheck, RegistrationResult, check_alignment, icp
from meshwright.cloud.merge import MergeResult, merge, merge_close_points
from meshwright.cloud.multiscan import MultiScanResult, PairReport, register_scans
from meshwright.cloud.normals import (
    estimate_normals,
    orient_normals_consistent,
    orient_normals_towards,
)
from meshwright.cloud.outliers import remove_isolated, remove_radius, remove_statistical
from meshwright.cloud.sections import CrossSection, cross_section
from meshwright.cloud.segmentation import (
    PlaneSegment,
    PlanesSegmentation,
    explode,
    segment_plane_ransac,
    segment_planes,
)
from meshwright.cloud.selection import (
    crop_box,
    crop_slab,
    crop_sphere,
    points_in_polygon,
    select_polygon_in_view,
)
from meshwright.cloud.transforms import normalize, scale, scale_axes_to_box, transform

__all__ = [
    "AlignmentCheck",
    "CircleFit",
    "CrossSection",
    "CylinderFit",
    "FitResult",
    "LineFit",
    "MergeResult",
    "MultiScanResult",
    "PairReport",
    "PlaneFit",
    "PlaneSegment",
    "PlanesSegmentation",
    "RansacFit",
    "RegistrationResult",
    "SphereFit",
    "check_alignment",
    "crop_box",
    "crop_slab",
    "crop_sphere",
    "cross_section",
    "estimate_normals",
    "explode",
    "farthest_point_downsample",
    "fit_circle",
    "fit_cylinder",
    "fit_line",
    "fit_plane",
    "fit_shape",
    "fit_sphere",
    "fpfh",
    "grid_downsample",
    "icp",
    "merge",
    "merge_close_points",
    "normalize",
    "orient_normals_consistent",
    "orient_normals_towards",
    "points_in_polygon",
    "random_downsample",
    "ransac_circle",
    "ransac_cylinder",
    "ransac_line",
    "ransac_plane",
    "ransac_sphere",
    "register_global",
    "register_scans",
    "remove_isolated",
    "remove_radius",
    "remove_statistical",
    "scale",
    "scale_axes_to_box",
    "segment_plane_ransac",
    "segment_planes",
    "select_polygon_in_view",
    "transform",
    "voxel_downsample",
]
