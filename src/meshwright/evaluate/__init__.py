"""evaluate: accuracy of results against ground truth (distances, statistics, stereo,
camera trajectories, sphere radius)."""

from meshwright.evaluate.distances import distance_statistics, point_to_mesh_distances
from meshwright.evaluate.sphere import (
    SphereEstimate,
    SphereTableRow,
    evaluate_sphere,
    sphere_accuracy_table,
    sphere_from_normals,
    sphere_least_squares,
)
from meshwright.evaluate.stereo import StereoEvaluation, evaluate_disparity, read_ground_truth
from meshwright.evaluate.trajectory import (
    absolute_trajectory_error,
    align_trajectory,
    position_errors,
    relative_pose_error,
)

__all__ = [
    "SphereEstimate",
    "SphereTableRow",
    "StereoEvaluation",
    "absolute_trajectory_error",
    "align_trajectory",
    "distance_statistics",
    "evaluate_disparity",
    "evaluate_sphere",
    "point_to_mesh_distances",
    "position_errors",
    "read_ground_truth",
    "relative_pose_error",
    "sphere_accuracy_table",
    "sphere_from_normals",
    "sphere_least_squares",
]
