"""geometry: photogrammetric estimation with precision (seeds 000 and 002).

- :mod:`.dlt`, :mod:`.dlt_calibration`: normalised DLT from control points, decomposition into
  K, R, T, the iteration of seed 002 eq. 2.16, nonlinear refinement with distortion.
- :mod:`.resection`: spatial resection (PnP + least squares) with pose covariance.
- :mod:`.intersection`: forward ray intersection (seed 000) with per-point covariance, vectorised.
- :mod:`.bundle`: bundle adjustment with self-calibration, covariances by Schur complement.
"""

from meshwright.geometry.bundle import BundleConvergenceError, BundleResult, bundle_adjust
from meshwright.geometry.camera_refine import CameraRefinement, refine_cameras
from meshwright.geometry.dlt import (
    decompose_projection_matrix,
    dlt_projection_matrix,
    dlt_triangulate,
    normalize_points_2d,
    normalize_points_3d,
    projection_center,
)
from meshwright.geometry.dlt_calibration import DLTCamera, DLTResult, calibrate_dlt
from meshwright.geometry.intersection import (
    IntersectionFlag,
    IntersectionResult,
    intersect,
    intersect_dense,
    triangulate_linear,
)
from meshwright.geometry.resection import ResectionResult, resect

__all__ = [
    "BundleConvergenceError",
    "BundleResult",
    "CameraRefinement",
    "DLTCamera",
    "DLTResult",
    "IntersectionFlag",
    "IntersectionResult",
    "ResectionResult",
    "bundle_adjust",
    "calibrate_dlt",
    "decompose_projection_matrix",
    "dlt_projection_matrix",
    "dlt_triangulate",
    "intersect",
    "intersect_dense",
    "normalize_points_2d",
    "normalize_points_3d",
    "projection_center",
    "refine_cameras",
    "resect",
    "triangulate_linear",
]
